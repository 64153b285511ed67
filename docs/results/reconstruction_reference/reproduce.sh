#!/usr/bin/env bash
# Reference codes on MetaWorld MT50 x 10 demonstrations (no BAAT variant): ground-truth replay, per-dim 256-bin
# quantization, PCA-16/32/64 real-valued codes and the Gaussian rate-distortion bound at 159 bits per chunk,
# on the held-out split of configs/tokenizer_cpu.yaml, with replay of the held-out demos and of one training
# demo per task.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/reconstruction_reference
record_mt50_demos "$OUT/data"
python scripts/benchmark_reconstruction.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu \
  --out "$OUT/reconstruction" --variants "" --replay-train-per-task 1
