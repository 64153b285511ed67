#!/usr/bin/env bash
# The MLP behaviour-cloning floor (--policy.type=mlp_bc: 3 x 256 GELU, one step, lr 1e-2) on MetaWorld MT50 state:
# one recording, then the comparison harness, 3000 steps at batch 64, training seed 1000, lerobot-eval MT50 x 10
# episodes (seeds 1000-1009).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_mlp_bc
record_mt50_demos "$OUT/data"
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods mlp_bc --seeds 1000 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 \
  --jobs 1 --out "$OUT/compare" --resume
