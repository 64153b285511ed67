#!/usr/bin/env bash
# Create (or reuse) .venv with Python >= 3.12 and install this package with the given extras.
#   scripts/setup_venv.sh test        # or: bench
set -euo pipefail
EXTRAS="${1:-test}"
cd "$(dirname "$0")/.."

find_python() {
  local candidates=("${PYTHON312:-}" python3.12 python3.13 python3)
  for py in "${candidates[@]}"; do
    [[ -n "$py" ]] || continue
    if command -v "$py" >/dev/null 2>&1 && "$py" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      echo "$py"; return 0
    fi
  done
  # pyenv installs whose shim is not the active version
  for py in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3; do
    if [[ -x "$py" ]]; then echo "$py"; return 0; fi
  done
  return 1
}

if [[ ! -x .venv/bin/python ]]; then
  PY="$(find_python)" || { echo "setup_venv.sh: Python >= 3.12 not found (lerobot 0.6.1 needs it); set PYTHON312=/path/to/python3.12" >&2; exit 1; }
  echo "setup_venv.sh: creating .venv with $PY"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[${EXTRAS}]"
# gym_aloha's MuJoCo model files for env.type=aloha_state, without its pins (mujoco<3.9, dm-control): see pyproject.toml.
.venv/bin/python -m pip install --quiet --no-deps "gym-aloha>=0.1.4,<0.2"
