#!/usr/bin/env bash
# LeRobot's Diffusion Policy (2-level U-Net down_dims [96,192], 2 observation steps, horizon 16 / 8 executed,
# 10 DDIM steps, lr 3e-4) on MetaWorld MT50 state through the comparison harness: 3000 steps at batch 64,
# training seed 1000, lerobot-eval MT50 x 10 episodes (seeds 1000-1009). The measured row used demonstrations
# with independent per-step noise (the recorder's earlier default), hence --perturbation.noise_kind=iid.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_diffusion
record_mt50_demos "$OUT/data" --perturbation.noise_kind=iid
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods diffusion --seeds 1000 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 \
  --jobs 1 --out "$OUT/compare" --resume
