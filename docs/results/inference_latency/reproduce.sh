#!/usr/bin/env bash
# Per-chunk latency at batch 1, one torch thread, random weights of MetaWorld-state sizes: BAAT's cpu preset and
# paper size, LeRobot's ACT at three sizes and a small Diffusion Policy, built from their configs in one run, then
# the cost of a decision: the cpu preset's and the same-width ACT's fresh chunks in interleaved rounds.
# Wall times: they grow with the machine's load (the measured table ran on an idle machine, two runs).
set -euo pipefail
cd "$(dirname "$0")/../../.."
bash scripts/setup_venv.sh bench
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for run in 1 2; do  # two runs: the spread between them is the noise
  .venv/bin/python scripts/benchmark_inference.py --threads 1 --skip-dp-default --repeats 101 \
    --out "outputs/inference_latency/run$run.md"
done
