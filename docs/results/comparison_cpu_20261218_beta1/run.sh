#!/usr/bin/env bash
# Session 6 (2026-12-18): the tokenizer preset with smooth_l1_beta 1.0, then BAAT vs ACT side by side in one
# harness invocation on session 5's data (outputs/s5/data), same seeds, budget and evaluation seeds; then the
# tokenizers' replay SR (3 demos per task, strict and with an 8-step tail) and both methods replanning every 8.
# Run from a snapshot checkout whose .venv links to the main one: bash docs/results/comparison_cpu_20261218_beta1/run.sh
set -euo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd "$(dirname "$0")/../../.."
B=.venv/bin
O=${OUT:-outputs/s6}
DATA=${DATA:-outputs/s5/data}
HERE=docs/results/comparison_cpu_20261218_beta1
mkdir -p "$O"
date
$B/python scripts/compare_metaworld.py --dataset-root "$DATA" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1000,1001 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 \
  --out "$O/compare" --methods baat,act
date
for seed in 1000 1001; do
  $B/python -m lerobot_baat.benchmark.replay_sr --tokenizer="$O/compare/runs/baat/seed$seed/tokenizer/tokenizer" \
    --dataset_root="$DATA" --repo_id=local/metaworld_cpu --max_episodes_per_task=3 --tail_steps=8 \
    --out="$O/replay_sr_s$seed.json" > "$O/replay_s$seed.log" 2>&1 &
done
wait
RUNS="$O/compare/runs" OUT="$O" bash docs/results/comparison_cpu_20261218/run_exec.sh 8
$B/python docs/results/comparison_cpu_20261218/summarize.py "$O" "$HERE"
date
