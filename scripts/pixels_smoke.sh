#!/usr/bin/env bash
# BAAT from pixels end to end on LeRobot's own MetaWorld env, smoke sizes (plumbing, not a useful policy):
# record 2 tasks x 2 scripted demos as LeRobot's pixel features (64 px), train both stages with lerobot-train,
# evaluate with unmodified lerobot-eval --env.type=metaworld (1 episode of the first task, 480x480 frames resized by
# the policy's pre-processor). Usage: bash scripts/pixels_smoke.sh [--out DIR]   (default outputs/pixels_smoke)
set -euo pipefail
OUT=outputs/pixels_smoke
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    -h|--help) sed -n 2,5p "$0"; exit 0 ;;
    *) echo "pixels_smoke.sh: unknown argument '$1' (expected [--out DIR])" >&2; exit 2 ;;
  esac
done
TASKS="reach-v3,drawer-close-v3"
SIZE=64
REPO_ID=local/metaworld_pixels_smoke
export MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HUB_OFFLINE=1 OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
mkdir -p "$OUT"
: > "$OUT/timings.txt"
step() {  # step NAME CMD...: run, log the command and its wall time
  local name="$1"; shift
  echo "$*" >> "$OUT/commands.txt"
  local t0=$SECONDS
  "$@"
  echo "$name $((SECONDS - t0)) s" | tee -a "$OUT/timings.txt"
}
[ -d "$OUT/data" ] || step record lerobot-baat-record-metaworld --obs_type=pixels_agent_pos --image_size=$SIZE \
  --tasks="$TASKS" --episodes_per_task=2 --episode_length=200 --repo_id=$REPO_ID --root="$OUT/data"
rm -rf "$OUT/train"
step train lerobot-train --config_path=configs/baat_metaworld_pixels_smoke.yaml \
  --dataset.repo_id=$REPO_ID --dataset.root="$OUT/data" --output_dir="$OUT/train" --job_name=pixels_smoke
rm -rf "$OUT/eval"
# One episode of one task: LeRobot's metaworld env runs an episode to 500 steps unless it succeeds (it does not read
# --env.episode_length) at ~0.3 s a rendered step here, so each failed episode costs minutes.
step eval lerobot-eval --policy.path="$OUT/train/checkpoints/last/pretrained_model" --env.type=metaworld \
  --env.task="${TASKS%%,*}" --eval.n_episodes=1 --eval.batch_size=1 --policy.device=cpu --seed=1000 \
  --output_dir="$OUT/eval"
