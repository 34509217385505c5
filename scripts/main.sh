#!/usr/bin/env bash
# The main job: set up .venv if needed, then run the default scenario end to end (every node
# as its own process, a recorded bag, a summary and a figure in output/<scenario>/).
# Extra arguments go to marco_polo (see: .venv/bin/marco_polo --help).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/bootstrap.sh"
cd "$root"
exec "$root/.venv/bin/marco_polo" "$@"
