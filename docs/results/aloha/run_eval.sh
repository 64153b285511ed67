#!/usr/bin/env bash
# usage: [EVAL_SEED=1000] run_eval.sh RUN_DIR [extra flags]   (seed 1000 -> RUN_DIR/eval, else RUN_DIR/eval_seed<S>)
set -e
cd /work/main
D=$1; shift
SEED=${EVAL_SEED:-1000}; NAME=eval; [[ $SEED == 1000 ]] || NAME=eval_seed$SEED
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
t0=$(date +%s)
.venv/bin/lerobot-eval --policy.path=$D/train/checkpoints/last/pretrained_model --policy.device=cpu \
  --env.type=aloha_state --env.task=transfer_cube --env.render_mode=null --eval.n_episodes=20 --eval.batch_size=10 \
  --eval.use_async_envs=false --seed=$SEED --output_dir=$D/$NAME "$@" > $D/$NAME.log 2>&1
echo "${NAME}_s $(( $(date +%s) - t0 ))" >> $D/timings.txt
