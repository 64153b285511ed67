#!/usr/bin/env bash
# The main job (BAAT, MetaWorld MT50 state, cpu preset): scripts/main.sh (it runs scripts/setup_venv.sh bench
# first), then the same checkpoint evaluated again at the paper's schedule, 16 of 20, on the same episodes.
# Writes outputs/metaworld_main/ (results.md/json/png, replay_sr.json, the tokenizer's metrics.json) and
# outputs/metaworld_main/exec16/ (the 16-of-20 table).
set -euo pipefail
cd "$(dirname "$0")/../../.."
OUT=outputs/metaworld_main
bash scripts/main.sh --preset cpu --out "$OUT"
export PATH="$PWD/.venv/bin:$PATH" OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
lerobot-eval --policy.path="$OUT/policy/checkpoints/last/pretrained_model" --policy.device=cpu \
  --policy.n_action_steps=16 --env.type=metaworld_state --env.task=mt50 --env.episode_length=500 \
  --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
  --output_dir="$OUT/eval_exec16"
python -m lerobot_baat.benchmark.report --eval_dir="$OUT/eval_exec16" --tasks=mt50 --out_dir="$OUT/exec16" \
  --method=baat_exec16 --title="BAAT on MetaWorld (cpu), the same checkpoint at 16 of 20"
