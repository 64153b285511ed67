#!/usr/bin/env bash
# The side-by-side checkpoints (outputs/s5/compare) evaluated replanning every STEPS steps: bash run_exec.sh 8 (or 4).
# n_action_steps does not enter training, so the checkpoints are reused. RUNS / OUT pick another harness run
# (default outputs/s5/compare/runs -> outputs/s5/execSTEPS). Run 2026-12-18 for 8 and 4, with
# PYTHONPATH at a snapshot of de64ac9 (the pre-layout code; the model code is the same).
set -uo pipefail
STEPS="${1:?usage: run_exec.sh STEPS (8 or 4)}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd "$(dirname "$0")/../../.."
B=.venv/bin
C=${RUNS:-outputs/s5/compare/runs}
O=${OUT:-outputs/s5}/exec$STEPS
mkdir -p $O
ev() {  # method seed
  $B/lerobot-eval --policy.path=$C/$1/seed$2/train/checkpoints/last/pretrained_model --policy.device=cpu \
    --policy.n_action_steps=$STEPS --env.type=metaworld_state --env.task=mt50 --env.render_mode=null \
    --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/$1/seed$2/eval > $O/${1}_s$2_eval.log 2>&1
  echo "$1 $2 rc=$? $(date)"
}
date
ev baat 1000 & ev act 1000 & wait
ev baat 1001 & ev act 1001 & wait
date
