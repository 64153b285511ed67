#!/usr/bin/env bash
# BAAT against LeRobot's ACT across nine training seeds on MetaWorld MT50 state: one recording, then the
# comparison harness with every schedule row (BAAT trained and evaluated at the cpu preset's every step, its
# checkpoint also at 16 of 20; ACT at 16 of 20, every step, with temporal ensembling and at 8 of 20). BAAT lr 1e-2, ACT width 128 lr 3e-4, 3000 policy steps at
# batch 64, lerobot-eval MT50 x 10 episodes (seeds 1000-1009). The harness writes comparison.md/.json/.png with
# the pooled and across-seeds paired differences; --resume continues a run that was cut off.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_seeds
record_mt50_demos "$OUT/data"
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods baat,baat_exec16,act,act_exec1,act_te,act_exec8 \
  --seeds 1000,1001,1002,1003,1004,1005,1006,1007,1008 --steps 3000 --batch-size 64 --eval-episodes 10 \
  --eval-seed 1000 --jobs 2 --out "$OUT/compare" --resume
