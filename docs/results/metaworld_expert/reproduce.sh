#!/usr/bin/env bash
# The scripted experts on MetaWorld MT50's evaluation episodes (seeds 1000-1009 per task, 500 steps): run as
# controllers (`direct`, the 100% of the closed-loop ceiling) and through the ceiling's oracle chunks (`expert`:
# 20 actions rolled out from a copy of the simulator, 5 executed), which must give the same episodes action for
# action. No checkpoint; the recording is read only to refuse its demonstration seeds.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_expert
record_mt50_demos "$OUT/data"
python scripts/ceiling_metaworld.py --tasks mt50 --episodes 10 --seed 1000 --replan 5 --horizon 20 \
  --modes direct,expert --dataset-root "$OUT/data" --out "$OUT/ceiling"
