#!/usr/bin/env bash
# The whole test suite: set up .venv if needed, lint (ruff, ament_flake8's rules), then pytest.
# Extra arguments go to pytest. ROS logs go to a temporary folder; every ROS test picks its
# own ROS_DOMAIN_ID (tests/conftest.py), so parallel or repeated runs never cross-talk.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/bootstrap.sh"
cd "$root"
"$root/.venv/bin/ruff" check .
logs="$(mktemp -d)"
trap 'rm -rf "$logs"' EXIT
export ROS_LOG_DIR="$logs" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
"$root/.venv/bin/python" -m pytest "$@"
