#!/usr/bin/env bash
# Session 19 (fresh host, its own recording): the preset tokenizer (6000 steps) against the same tokenizer at 12000
# steps, each followed by the preset BAAT policy (lr 1e-2, 3000 steps) and lerobot-eval every step, MT50 x 10,
# eval seeds 1000-1009, for training seeds 1005 and 1006. The two cores each run one chain; each chain runs one
# arm of each seed, so both chains take the same time:
#   SNAP=/work/snap19 OUT=/work/main/outputs/s19 bash docs/results/closed_loop_cpu_20261223/run_s19_tok12k.sh
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap19}
O=${OUT:-/work/main/outputs/s19}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
D=$O/data
# arm SEED ROW TOKENIZER_STEPS: tokenizer -> BAAT policy -> every-step eval, outputs under $O/seedSEED/ROW and $O/ROW_exec1.
arm() {
  local S=$1 ROW=$2 STEPS=$3 R=$O/seed$1/$2
  mkdir -p $R/logs
  lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
    --dataset.root=$D --output_dir=$R/tok --seed=$S --device=cpu --steps=$STEPS > $R/logs/tok.log 2>&1
  echo "$ROW tok $S rc=$? $(date)"
  lerobot-train --config_path=$SNAP/configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$R/tok/tokenizer \
    --policy.token_cache_dir=$R/token_cache --output_dir=$R/train --job_name=${ROW}_s$S \
    --dataset.repo_id=local/metaworld_cpu --dataset.root=$D --seed=$S --steps=3000 --batch_size=64 --num_workers=0 \
    --log_freq=150 --save_freq=3000 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu \
    --policy.push_to_hub=false --policy.optimizer_lr=0.01 --policy.scheduler_warmup_steps=200 > $R/logs/train.log 2>&1
  echo "$ROW train $S rc=$? $(date)"
  lerobot-eval --policy.path=$R/train/checkpoints/last/pretrained_model --policy.device=cpu --policy.n_action_steps=1 \
    --env.type=metaworld_state --env.task=mt50 --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 \
    --eval.use_async_envs=false --seed=1000 --output_dir=$O/${ROW}_exec1/seed$S/eval > $R/logs/eval.log 2>&1
  echo "$ROW eval $S rc=$? $(date)"
}
date
(arm 1005 tok6k 6000; arm 1006 tok12k 12000) &
(arm 1005 tok12k 12000; arm 1006 tok6k 6000) &
wait
echo "ALL DONE $(date)"
