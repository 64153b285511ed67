#!/usr/bin/env bash
# Session 15, after run_s15_exec1.sh (waits for its closing date in outputs/s15/run.log): BAAT's session-14
# checkpoints with the new --policy.temporal_ensemble_coeff=0.01 (ACT's temporal ensembling; a chunk every step),
# greedy and expected decoding, the same lerobot-eval command and episodes as run_s15_exec1.sh. As run, the queue
# was cut at 05:33 while baat_te ran (its xargs killed; both evaluations finished): baat_expected_te was not run.
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap15}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
I=/work/main/outputs/s14
O=/work/main/outputs/s15
# As run, the wait counted every line with a date, so it let this script start at 05:03 when run_s15_exec1.sh's
# first evaluation ended, beside its remaining ones (four evaluations at a time: wall times, not results, change).
until [[ $(grep -c "^Tue\|^Wed" $O/run.log) -ge 2 ]]; do sleep 30; done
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
printf '%s\n' "baat_te baat 1000 --policy.temporal_ensemble_coeff=0.01" "baat_te baat 1001 --policy.temporal_ensemble_coeff=0.01" \
  "baat_expected_te baat 1000 --policy.temporal_ensemble_coeff=0.01 --policy.decoding=expected" \
  "baat_expected_te baat 1001 --policy.temporal_ensemble_coeff=0.01 --policy.decoding=expected" \
  | xargs -P 2 -L 1 bash -c 'ev "$@"' _
date
