#!/usr/bin/env bash
# Session 18: across the preset's tokenizers of seeds 1003-1008 (6000 steps), held-out MSE and BAAT's every-step MT50
# success correlate (Pearson r -0.91). Twice the tokenizer steps (12000, ~19 min wall with two jobs on the 2 cores: the
# issue's 20-min budget), everything else as run_s16_seeds.sh's chain A (same seeds, data, policy command, episodes).
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap18}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
O=/work/main/outputs/s16
D=$O/data
common() { echo "--dataset.repo_id=local/metaworld_cpu --dataset.root=$D --seed=$1 --steps=3000 --batch_size=64 --num_workers=0 --log_freq=150 --save_freq=3000 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu --policy.push_to_hub=false"; }
chain() {
  for S in "$@"; do
    mkdir -p $O/seed$S/logs
    lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
      --dataset.root=$D --output_dir=$O/seed$S/tok_12k --seed=$S --device=cpu --tokenizer.align_weight=0.1 \
      --steps=12000 > $O/seed$S/logs/tok_12k.log 2>&1
    echo "tok_12k $S rc=$? $(date)"
    lerobot-train --config_path=$SNAP/configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$O/seed$S/tok_12k/tokenizer \
      --policy.token_cache_dir=$O/seed$S/runs/baat_tok12k/token_cache --output_dir=$O/seed$S/runs/baat_tok12k/train \
      --job_name=baat_tok12k_s$S $(common $S) --policy.optimizer_lr=0.01 --policy.scheduler_warmup_steps=200 \
      > $O/seed$S/logs/baat_tok12k_train.log 2>&1
    echo "baat_tok12k train $S rc=$? $(date)"
    lerobot-eval --policy.path=$O/seed$S/runs/baat_tok12k/train/checkpoints/last/pretrained_model \
      --policy.device=cpu --policy.n_action_steps=1 --env.type=metaworld_state --env.task=mt50 \
      --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
      --output_dir=$O/baat_tok12k_exec1/seed$S/eval > $O/seed$S/logs/baat_tok12k_exec1.log 2>&1
    echo "baat_tok12k_exec1 $S rc=$? $(date)"
  done
}
date
chain ${CHAIN_A:-1003} & chain ${CHAIN_B:-1004} & wait
echo "ALL DONE $(date)"
