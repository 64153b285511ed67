#!/usr/bin/env bash
# Session 18: is the fidelity tokenizer (smooth_l1_beta 1.0, held-out MSE below the 0.02) better for a policy that
# replans every step? Session 5 (2026-12-18) measured it 5.4 points worse at 16 of 20. Same host recording as sessions
# 16-17 (outputs/s16/data), same training seeds as their baat_exec1 rows (pairs per seed, same lerobot-eval episodes),
# exactly their commands plus --tokenizer.smooth_l1_beta=1.0. Two chains, one per core.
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
      --dataset.root=$D --output_dir=$O/seed$S/tok_beta1 --seed=$S --device=cpu --tokenizer.align_weight=0.1 \
      --tokenizer.smooth_l1_beta=1.0 > $O/seed$S/logs/tok_beta1.log 2>&1
    echo "tok_beta1 $S rc=$? $(date)"
    lerobot-train --config_path=$SNAP/configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$O/seed$S/tok_beta1/tokenizer \
      --policy.token_cache_dir=$O/seed$S/runs/baat_beta1/token_cache --output_dir=$O/seed$S/runs/baat_beta1/train \
      --job_name=baat_beta1_s$S $(common $S) --policy.optimizer_lr=0.01 --policy.scheduler_warmup_steps=200 \
      > $O/seed$S/logs/baat_beta1_train.log 2>&1
    echo "baat_beta1 train $S rc=$? $(date)"
    lerobot-eval --policy.path=$O/seed$S/runs/baat_beta1/train/checkpoints/last/pretrained_model \
      --policy.device=cpu --policy.n_action_steps=1 --env.type=metaworld_state --env.task=mt50 \
      --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
      --output_dir=$O/baat_beta1_exec1/seed$S/eval > $O/seed$S/logs/baat_beta1_exec1.log 2>&1
    echo "baat_beta1_exec1 $S rc=$? $(date)"
  done
}
date
chain ${CHAIN_A:-1003 1005} & chain ${CHAIN_B:-1004 1006} & wait
echo "ALL DONE $(date)"
