#!/usr/bin/env bash
# Issue 9: BAAT's AR policy on FAST tokens, MT50, the harness's baat_fast commands (from its --dry-run) for one
# training seed: bash run_fast.sh 1000 (run 2026-12-18 for 1000 and 1001). The evaluation runs as two
# lerobot-eval processes over the two halves of MT50 (fast_summary.py joins them).
set -euo pipefail
SEED="${1:?usage: run_fast.sh SEED}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd "$(dirname "$0")/../../.."
B=.venv/bin
D=outputs/s5/data
R=outputs/s5/fast/runs/baat_fast/seed$SEED
mkdir -p $R
date
$B/lerobot-baat-train-tokenizer --dataset.repo_id=local/metaworld_cpu --dataset.root=$D --output_dir=$R/tokenizer --seed=$SEED --device=cpu --tokenizer.kind=fast > $R/tokenizer.log 2>&1
$B/lerobot-train --config_path=configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$R/tokenizer/tokenizer --policy.token_cache_dir=$R/token_cache --dataset.repo_id=local/metaworld_cpu --dataset.root=$D --output_dir=$R/train --job_name=baat_fast_s$SEED --seed=$SEED --steps=3000 --batch_size=64 --num_workers=0 --log_freq=150 --save_freq=3000 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu --policy.push_to_hub=false --policy.optimizer_lr=0.01 --policy.scheduler_warmup_steps=200 > $R/train.log 2>&1
date
read -r FIRST SECOND < <($B/python -c "from lerobot_baat.benchmark.envs.metaworld_state import task_list; t=task_list('mt50'); print(','.join(t[:25]), ','.join(t[25:]))")
for half in 1 2; do
  T=$([ $half = 1 ] && echo "$FIRST" || echo "$SECOND")
  $B/lerobot-eval --policy.path=$R/train/checkpoints/last/pretrained_model --policy.device=cpu --env.type=metaworld_state --env.task=$T --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 --output_dir=$R/eval_half$half > $R/eval_half$half.log 2>&1 &
done
wait
date
