#!/usr/bin/env bash
# Session 14, beside and after run_s14.sh: (1) baat's own checkpoints evaluated with decoding=expected (no
# retraining; the harness's eval command with --policy.decoding=expected), as soon as each exists; (2) once
# run_s14.sh is done, act added to each seed's harness output (--resume: baat's and baat_actloss's stages reused,
# act trained and evaluated with the same data, seed, budget and episodes, so comparison.md holds all three rows).
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap3}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
O=/work/main/outputs/s14
common="--dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 --preset cpu --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --replay-episodes-per-task 0"
expected() {  # seed
  local ck=$O/actloss_s$1/runs/baat/seed$1/train/checkpoints/last/pretrained_model
  until [[ -f $ck/model.safetensors && -f $ck/train_config.json ]]; do sleep 30; done
  sleep 30
  lerobot-eval --policy.path=$ck --policy.device=cpu --policy.decoding=expected --env.type=metaworld_state --env.task=mt50 \
    --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/expected_s$1/eval > $O/expected_s$1.log 2>&1
  echo "expected $1 rc=$? $(date)"
}
date
expected 1000 & expected 1001 &
until grep -q "^Tue\|^Wed" <(tail -n +2 $O/run.log) 2>/dev/null; do sleep 60; done  # run_s14.sh's closing date
wait
for S in 1000 1001; do
  python scripts/compare_metaworld.py $common --seeds $S --jobs 1 --out $O/actloss_s$S --methods baat,baat_actloss,act \
    --baat-tokenizer $O/tok/seed$S/tokenizer --resume > $O/act_s$S.log 2>&1 &
done
wait
date
