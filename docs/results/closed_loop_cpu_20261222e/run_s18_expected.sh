#!/usr/bin/env bash
# Session 18: expected-coordinate decoding (--policy.decoding=expected) replanning every step, on the preset-tokenizer BAAT
# checkpoints of sessions 16-17 (training seeds 1003-1006), the same lerobot-eval episodes as their baat_exec1 rows
# (greedy labels): an evaluation-only pair. Two evaluations at a time, one per core. Session 18 ran seeds 1003 and 1004
# only (the 1005 / 1006 evaluations were cut to give the cores to run_s18_tok12k.sh).
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap18}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
O=/work/main/outputs/s16
ev() {
  for S in "$@"; do
    lerobot-eval --policy.path=$O/seed$S/runs/baat/train/checkpoints/last/pretrained_model \
      --policy.device=cpu --policy.n_action_steps=1 --policy.decoding=expected --env.type=metaworld_state --env.task=mt50 \
      --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
      --output_dir=$O/baat_expected_exec1/seed$S/eval > $O/seed$S/logs/baat_expected_exec1.log 2>&1
    echo "baat_expected_exec1 $S rc=$? $(date)"
  done
}
date
ev ${CHAIN_A:-1003 1005} & ev ${CHAIN_B:-1004 1006} & wait
echo "ALL DONE $(date)"
