#!/usr/bin/env bash
# The paper's ablation tables V-VIII at cpu scale on MetaWorld MT50 state: one recording, then
# scripts/ablations_metaworld.py (each row: the cpu tokenizer preset with one flag changed, BAAT's policy at
# 16 of 20, lr 1e-2, 3000 steps at batch 64, lerobot-eval MT50 x 10 episodes, seeds 1000-1009; replay SR on 3
# demos per task) for training seeds 1000 and 1001. Writes ablations.md/.json/.png; --resume continues a run.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_ablations
record_mt50_demos "$OUT/data"
python scripts/ablations_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --tables V,VI,VII,VIII --seeds 1000,1001 --steps 3000 --batch-size 64 --eval-episodes 10 \
  --eval-seed 1000 --replay-episodes-per-task 3 --jobs 2 --out "$OUT/ablations" --resume
