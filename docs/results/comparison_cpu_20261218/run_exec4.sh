#!/usr/bin/env bash
# After the side-by-side pipeline: the same checkpoints evaluated replanning every 8 steps (n_action_steps=4).
set -uo pipefail
export PYTHONPATH=/work/snap OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap
B=/work/main/.venv/bin
C=/work/main/outputs/s5/compare/runs
O=/work/main/outputs/s5/exec4

mkdir -p $O
ev() {  # method seed
  $B/lerobot-eval --policy.path=$C/$1/seed$2/train/checkpoints/last/pretrained_model --policy.device=cpu \
    --policy.n_action_steps=4 --env.type=metaworld_state --env.task=mt50 --env.render_mode=null \
    --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/$1/seed$2/eval > $O/${1}_s$2_eval.log 2>&1
  echo "$1 $2 rc=$? $(date)"
}
date
ev baat 1000 & ev act 1000 & wait
ev baat 1001 & ev act 1001 & wait
date
