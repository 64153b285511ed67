#!/usr/bin/env bash
# Speed of the batched Soft-DTW kernel (lerobot_baat.tokenizer.soft_dtw.pairwise_soft_dtw) against the plain
# recursion and tslearn, and select_pairs end to end, on one CPU thread (scripts/benchmark_soft_dtw.py).
set -euo pipefail
cd "$(dirname "$0")/../../.."
bash scripts/setup_venv.sh bench
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
.venv/bin/python scripts/benchmark_soft_dtw.py --threads 1 --out outputs/soft_dtw_speed/benchmark_soft_dtw.md
