#!/usr/bin/env bash
# Session 15, started at 05:33 beside the last four evaluations of run_s15_exec1.sh / run_s15_te.sh (whose queues were
# cut there: their baat_expected rows moved here or were dropped, for time): ACT at 4 and 8 of 20 executed, BAAT at 4,
# and BAAT with decoding=expected every step, on session 14's checkpoints with the same lerobot-eval command and
# episodes, so that BAAT every step meets ACT at its best schedule on this host. Two evaluations at a time.
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap15}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
I=/work/main/outputs/s14
O=/work/main/outputs/s15
ev() {  # row method seed n_action_steps extra-flags...
  local row=$1 method=$2 seed=$3 steps=$4; shift 4
  lerobot-eval --policy.path=$I/actloss_s$seed/runs/$method/seed$seed/train/checkpoints/last/pretrained_model \
    --policy.device=cpu --policy.n_action_steps=$steps "$@" --env.type=metaworld_state --env.task=mt50 \
    --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/$row/seed$seed/eval > $O/${row}_s$seed.log 2>&1
  echo "$row $seed rc=$? $(date)"
}
export -f ev; export I O
date
printf '%s\n' "act_exec4 act 1000 4" "act_exec4 act 1001 4" "act_exec8 act 1000 8" "act_exec8 act 1001 8" \
  "baat_expected_exec1 baat 1000 1 --policy.decoding=expected" "baat_expected_exec1 baat 1001 1 --policy.decoding=expected" \
  "baat_exec4 baat 1000 4" "baat_exec4 baat 1001 4" \
  | xargs -P 2 -L 1 bash -c 'ev "$@"' _
date
