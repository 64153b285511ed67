#!/usr/bin/env bash
# Session 6 (2026-12-18): BAAT with the fidelity setting of the loss (smooth_l1_beta 1.0) vs ACT side by side in
# one harness invocation on session 5's data (outputs/s5/data), same seeds, budget and evaluation seeds as
# session 5's beta-0.1 run; beside it the lambda 0 row at seed 1000; then the tokenizers' replay SR (3 demos
# per task, strict and with an 8-step tail). Usage: bash docs/results/comparison_cpu_20261218_beta1/run.sh
#
# As run on 2026-12-18 (commit 1881756) these were `--methods baat,act` and `--methods baat,baat_noalign`
# while configs/tokenizer_cpu.yaml had smooth_l1_beta 1.0; the preset went back to 0.1 afterwards (the policy
# on the beta-1 tokens is worse), so the same runs are now the opt-in methods baat_beta1 / baat_beta1_noalign
# (identical commands but for the one --tokenizer.smooth_l1_beta=1.0 flag).
set -euo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd "$(dirname "$0")/../../.."
B=.venv/bin
O=${OUT:-outputs/s6}
DATA=${DATA:-outputs/s5/data}
common=(--dataset-root "$DATA" --repo-id local/metaworld_cpu --tasks mt50 --preset cpu --steps 3000 --batch-size 64
        --eval-episodes 10 --eval-seed 1000 --jobs 2)
date
$B/python scripts/compare_metaworld.py "${common[@]}" --seeds 1000,1001 --out "$O/compare" --methods baat_beta1,act
$B/python scripts/compare_metaworld.py "${common[@]}" --seeds 1000 --out "$O/align" --methods baat_beta1,baat_beta1_noalign
for seed in 1000 1001; do
  $B/python -m lerobot_baat.benchmark.replay_sr --tokenizer="$O/compare/runs/baat_beta1/seed$seed/tokenizer/tokenizer" \
    --dataset_root="$DATA" --repo_id=local/metaworld_cpu --max_episodes_per_task=3 --tail_steps=8 \
    --out="$O/replay_sr_s$seed.json" > "$O/replay_s$seed.log" 2>&1
done
$B/python -m lerobot_baat.benchmark.replay_sr --tokenizer="$O/align/runs/baat_beta1_noalign/seed1000/tokenizer/tokenizer" \
  --dataset_root="$DATA" --repo_id=local/metaworld_cpu --max_episodes_per_task=3 --tail_steps=8 \
  --out="$O/replay_noalign_s1000.json" > "$O/replay_noalign.log" 2>&1
date
