#!/usr/bin/env bash
# The tokenizer's training step on the cpu preset (configs/tokenizer_cpu.yaml), with the Soft-DTW pair selection
# inline and one batch ahead on a worker thread; random data of MetaWorld's shape, one torch thread. Run it on an
# otherwise idle machine: the selection-ahead column needs a free core.
set -euo pipefail
cd "$(dirname "$0")/../../.."
bash scripts/setup_venv.sh bench
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for run in 1 2; do  # two runs: the spread between them is the noise
  .venv/bin/python scripts/benchmark_tokenizer.py --threads 1 --repeats 5 --skip-paper \
    --out "outputs/tokenizer_step_time/run$run.md"
done
