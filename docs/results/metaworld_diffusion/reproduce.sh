#!/usr/bin/env bash
# LeRobot's Diffusion Policy (2-level U-Net down_dims [96,192], 2 observation steps, horizon 16 / 8 executed,
# 10 DDIM steps, lr 3e-4) on MetaWorld MT50 state through the comparison harness: 3000 steps at batch 64,
# training seed 1000, lerobot-eval MT50 x 10 episodes (seeds 1000-1009). The measured row used demonstrations
# with independent per-step noise (the recorder's earlier default), hence --perturbation.noise_kind=iid.
set -euo pipefail
cd "$(dirname "$0")/../../.."
bash scripts/setup_venv.sh bench
export PATH="$PWD/.venv/bin:$PATH" OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
OUT=outputs/metaworld_diffusion
if [[ ! -f "$OUT/data/meta/info.json" ]]; then
  lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=10 --root="$OUT/data" \
    --repo_id=local/metaworld_cpu --episode_length=500 --perturbation.noise_kind=iid
fi
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods diffusion --seeds 1000 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 \
  --jobs 1 --out "$OUT/compare" --resume
