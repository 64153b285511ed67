#!/usr/bin/env bash
# BAAT from pixels beside LeRobot's ACT and Diffusion Policy on the same frames, one harness run (the harness's
# metaworld_pixels cpu preset): 5 short MetaWorld tasks x 10 scripted demos recorded in LeRobot's own observation
# format at 64 px (camera corner2, agent_pos), 2000 policy steps at batch 32 for every method, every policy
# evaluated by lerobot-eval on LeRobot's own metaworld env (480 px frames, resized by each saved pre-processor)
# on 5 episodes per task (seeds 1000-1004), one env at a time; BAAT also at 16 of 20 and ACT with temporal
# ensembling on the same checkpoints. Writes outputs/metaworld_pixels/{data,compare}.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_pixels
TASKS=handle-press-v3,coffee-button-v3,handle-press-side-v3,plate-slide-side-v3,door-unlock-v3
if [[ ! -f "$OUT/data/meta/info.json" ]]; then
  lerobot-baat-record-metaworld --obs_type=pixels_agent_pos --image_size=64 --tasks="$TASKS" --episodes_per_task=10 \
    --root="$OUT/data" --repo_id=local/metaworld_pixels_cpu --episode_length=500
fi
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_pixels_cpu --preset cpu \
  --methods baat,act,diffusion,baat_exec16,act_te --seeds "${SEEDS:-1000}" --jobs 2 --out "$OUT/compare" --resume
