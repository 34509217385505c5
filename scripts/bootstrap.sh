#!/usr/bin/env bash
# Create or bring up to date .venv: the pinned dependencies, then the five packages
# (editable, so the tests and the main job always run the tree as it is). Idempotent: a
# stamp of requirements.txt and the packages' build files skips work that is already done.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
python="${PYTHON:-python3}"
packages=(mp_msgs_py mp_sim mp_tracker mp_pursuit mp_planner mp_bringup)

stamp_of() {
  (cd "$root" && cat requirements.txt src/*/setup.py src/*/setup.cfg src/*/package.xml) \
    | sha256sum | cut -d' ' -f1
}
want="$(stamp_of)"
if [ -x "$venv/bin/python" ] && [ "$(cat "$venv/.mp-stamp" 2>/dev/null)" = "$want" ]; then
  exit 0
fi
echo "bootstrap: setting up $venv (dependencies pinned in requirements.txt)" >&2
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$root/requirements.txt"
editable=()
for p in "${packages[@]}"; do editable+=(-e "$root/src/$p"); done
PYTHONWARNINGS=ignore "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
  --no-build-isolation "${editable[@]}"
echo "$want" > "$venv/.mp-stamp"
echo "bootstrap: done" >&2
