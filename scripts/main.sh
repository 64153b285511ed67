#!/usr/bin/env bash
# The main job: venv + benchmark extras, then the MetaWorld MT50 quickstart on the CPU preset.
#   scripts/main.sh [--preset smoke|cpu|paper] [--out DIR]     (default: --preset cpu)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh bench
export PATH="$PWD/.venv/bin:$PATH" PYTHON="$PWD/.venv/bin/python"
# One thread per process: with torch's default (one per core) the tokenizer ran ~10x slower (2.4 s/step
# instead of 0.3) on a 2-core machine that had other jobs; set OMP_NUM_THREADS yourself to override.
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" MKL_NUM_THREADS="${MKL_NUM_THREADS:-1}"
if [[ " $* " != *" --preset"* ]]; then set -- --preset cpu "$@"; fi
exec bash scripts/quickstart.sh "$@"
