#!/usr/bin/env bash
# Latency of the 2026-12-18 comparison's trained checkpoints (MT50 x 10 data, 3000 steps), one after another in one
# invocation so that they share the machine's load: bash docs/results/inference_20261218/trained/run.sh OUTDIR
set -euo pipefail
out=${1:?OUTDIR}
mkdir -p "$out"
for run in s5/compare/runs/baat/seed1000 s5/compare/runs/act/seed1000 s5/fast/runs/baat_fast/seed1000 \
           s5/compare/runs/baat/seed1001 s5/compare/runs/act/seed1001; do
  name=$(echo "$run" | awk -F/ '{print $4"_"$5}')
  OMP_NUM_THREADS=1 python -m lerobot_baat.benchmark.latency \
    --policy_path="outputs/$run/train/checkpoints/003000/pretrained_model" --dataset_root=outputs/s5/data \
    --repo_id=local/metaworld_cpu --out="$out/$name.json" 2>&1 | grep "ms per fresh chunk"
done
