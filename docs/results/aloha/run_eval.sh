#!/usr/bin/env bash
# usage: run_eval.sh RUN_DIR [extra flags]
set -e
cd /work/main
D=$1; shift
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
t0=$(date +%s)
nice -n 19 .venv/bin/lerobot-eval --policy.path=$D/train/checkpoints/last/pretrained_model --policy.device=cpu \
  --env.type=aloha_state --env.task=transfer_cube --env.render_mode=null --eval.n_episodes=20 --eval.batch_size=10 \
  --eval.use_async_envs=false --seed=1000 --output_dir=$D/eval "$@" > $D/eval.log 2>&1
echo "eval_s $(( $(date +%s) - t0 ))" >> $D/timings.txt
