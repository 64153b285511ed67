#!/usr/bin/env bash
# The README's main job: venv + benchmark extras, then the MetaWorld MT50 quickstart on the CPU preset.
#   scripts/main.sh [--preset smoke|cpu|paper] [--out DIR]     (default: --preset cpu)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh bench
export PATH="$PWD/.venv/bin:$PATH" PYTHON="$PWD/.venv/bin/python"
if [[ " $* " != *" --preset"* ]]; then set -- --preset cpu "$@"; fi
exec bash scripts/quickstart.sh "$@"
