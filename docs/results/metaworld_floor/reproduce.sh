#!/usr/bin/env bash
# BAAT (replanning every step) against the one-step MLP floor (--policy.type=mlp_bc: 3 x 256 GELU, lr 1e-2) and
# the chunking control (mlp_bc_chunk: the same network predicting 20 actions, the first executed every step), on
# MetaWorld MT50 state, side by side in one harness run: one recording, 3000 policy steps at batch 64, lerobot-eval
# MT50 x 10 episodes (seeds 1000-1009) per training seed, three training seeds (SEEDS takes another comma list).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_floor
record_mt50_demos "$OUT/data"
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods baat,mlp_bc,mlp_bc_chunk --seeds "${SEEDS:-1000,1001,1002}" --steps 3000 --batch-size 64 \
  --eval-episodes 10 --eval-seed 1000 --jobs 2 --out "$OUT/compare" --resume
# The policy's side of seed 1000's checkpoint on MT50: teacher-forced and open-loop label accuracy per task (every
# 5th frame of 3 demonstrations per task) beside its closed-loop success.
CKPT="$OUT/compare/runs/baat/seed1000/train/checkpoints/last/pretrained_model"
python scripts/policy_side_metaworld.py --policy_path "$CKPT" --dataset_root "$OUT/data" --tasks mt50 \
  --eval greedy="$OUT/compare/runs/baat/seed1000/eval" --max_episodes_per_task 3 --frame_stride 5 --out "$OUT/policy_side"
# Then the closed-loop ceiling of seed 1000's tokens on the 11 tasks where the floor led BAAT most (the closed-loop
# findings' list): the expert, the expert's chunks through the tokenizer, the first k slots the oracle's and the rest
# the checkpoint's (k = 1, 8), and the checkpoint alone, on the same episodes.
python scripts/ceiling_metaworld.py \
  --policy-path "$CKPT" \
  --tasks shelf-place-v3,lever-pull-v3,pick-out-of-hole-v3,plate-slide-back-side-v3,push-wall-v3,basketball-v3,coffee-pull-v3,handle-pull-side-v3,plate-slide-v3,box-close-v3,push-back-v3 \
  --episodes 10 --seed 1000 --dataset-root "$OUT/data" --modes direct,tokens,prefix,policy --prefix-k 1,8 --out "$OUT/ceiling" \
  --eval-info "$OUT/compare/runs/baat/seed1000/eval" --eval-tasks mt50
