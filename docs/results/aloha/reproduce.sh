#!/usr/bin/env bash
# ALOHA transfer-cube (state): record 30 demos, train ACT and BAAT (2000 steps, batch 64), evaluate each on
# 20 episodes (seeds 1000-1019, disjoint from demo seeds 100000+), diagnose BAAT's history variants.
# Run from the repo root: bash docs/results/aloha/reproduce.sh   (everything goes to outputs/aloha/)
set -euo pipefail
cd "$(dirname "$0")/../../.."
S=docs/results/aloha
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL=egl
mkdir -p outputs/aloha
cp $S/run_act.sh $S/run_baat.sh $S/run_eval.sh outputs/aloha/
nice -n 19 .venv/bin/lerobot-baat-record-aloha --tasks=transfer_cube --episodes_per_task=30 --root=outputs/aloha/data \
  --repo_id=local/aloha_transfer_cube --seed=100000
bash outputs/aloha/run_act.sh && bash outputs/aloha/run_eval.sh outputs/aloha/act
bash outputs/aloha/run_baat.sh baat && bash outputs/aloha/run_eval.sh outputs/aloha/baat
nice -n 19 .venv/bin/python scripts/diagnose_closed_loop.py \
  --policy-path outputs/aloha/baat/train/checkpoints/last/pretrained_model --dataset-root outputs/aloha/data \
  --repo-id local/aloha_transfer_cube --episodes 20 --seed 1000 --variants executed,state_first,none,state_all \
  --out outputs/aloha/baat/diagnose
bash outputs/aloha/run_baat.sh baat_hd02 --tokenizer.history_dropout=0.2 && bash outputs/aloha/run_eval.sh outputs/aloha/baat_hd02
nice -n 19 .venv/bin/python scripts/diagnose_closed_loop.py \
  --policy-path outputs/aloha/baat_hd02/train/checkpoints/last/pretrained_model --dataset-root outputs/aloha/data \
  --repo-id local/aloha_transfer_cube --episodes 20 --seed 1000 --variants executed,state_first,none \
  --out outputs/aloha/baat_hd02/diagnose
