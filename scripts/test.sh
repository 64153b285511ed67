#!/usr/bin/env bash
# The README's test command: venv + test extras, then the whole suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh test
export HF_HUB_OFFLINE=1 MUJOCO_GL=egl
# Two workers: the suite is single-threaded tests, and CI runs on 2 cores.
exec .venv/bin/python -m pytest tests -q -n 2 "$@"
