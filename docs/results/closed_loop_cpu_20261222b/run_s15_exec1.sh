#!/usr/bin/env bash
# Session 15: session 14's checkpoints (outputs/s14/actloss_sS/runs/{baat,act}/seedS, same host and venv, so their
# 16-of-20 evaluations pair with these) evaluated replanning every step: BAAT greedy and expected decoding, ACT
# plain and ACT with LeRobot's temporal ensembling (coeff 0.01, the ACT paper's), all --policy.n_action_steps=1;
# n_action_steps does not enter training. Two evaluations at a time on the 2 cores. As run, the queue was cut at
# 05:33 after act_te had started (its xargs killed; the running evaluations finished): baat_expected_exec1 moved to
# run_s15_sched.sh.
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap15}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
I=/work/main/outputs/s14
O=/work/main/outputs/s15
mkdir -p $O
ev() {  # row method seed extra-flags...
  local row=$1 method=$2 seed=$3; shift 3
  lerobot-eval --policy.path=$I/actloss_s$seed/runs/$method/seed$seed/train/checkpoints/last/pretrained_model \
    --policy.device=cpu --policy.n_action_steps=1 "$@" --env.type=metaworld_state --env.task=mt50 \
    --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/$row/seed$seed/eval > $O/${row}_s$seed.log 2>&1
  echo "$row $seed rc=$? $(date)"
}
export -f ev; export I O
date
printf '%s\n' "baat_exec1 baat 1000" "baat_exec1 baat 1001" "act_exec1 act 1000" "act_exec1 act 1001" \
  "act_te act 1000 --policy.temporal_ensemble_coeff=0.01" "act_te act 1001 --policy.temporal_ensemble_coeff=0.01" \
  "baat_expected_exec1 baat 1000 --policy.decoding=expected" "baat_expected_exec1 baat 1001 --policy.decoding=expected" \
  | xargs -P 2 -L 1 bash -c 'ev "$@"' _
date
