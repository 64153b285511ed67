#!/usr/bin/env bash
# Run 1 used --config_path=configs/tokenizer_cpu.yaml (as of commit 59e2482) --steps=800 --save_freq=800 --tokenizer.matching_increments=true,
# which configs/tokenizer_aloha_cpu.yaml pins. History-dropout variant: run_baat.sh baat_hd02 --tokenizer.history_dropout=0.2
# usage: [TOKENIZER_CONFIG=yaml] [TOKENIZER=trained/tokenizer] [SEED=1000] [LR=1e-3] [POLICY_FLAGS="--policy.x=y ..."] run_baat.sh NAME [extra tokenizer flags...]
# TOKENIZER reuses a trained tokenizer (its folder with config.json) instead of training one; SEED is the policy's seed.
set -e
cd /work/main
NAME=$1; shift
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
D=${ALOHA_OUT:-outputs/aloha}/$NAME; mkdir -p $D
t0=$(date +%s)
if [[ -n "${TOKENIZER:-}" ]]; then mkdir -p $D/tokenizer; ln -sfn "$(realpath "$TOKENIZER")" $D/tokenizer/tokenizer; else
.venv/bin/lerobot-baat-train-tokenizer --config_path=${TOKENIZER_CONFIG:-configs/tokenizer_aloha_cpu.yaml} \
  --dataset.repo_id=local/aloha_transfer_cube --dataset.root=${ALOHA_OUT:-outputs/aloha}/data --output_dir=$D/tokenizer \
  --seed=1000 --device=cpu "$@" > $D/tokenizer.log 2>&1
fi
t1=$(date +%s); echo "tokenizer_s $((t1-t0))" > $D/timings.txt
.venv/bin/lerobot-train --config_path=configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$D/tokenizer/tokenizer \
  --policy.token_cache_dir=$D/token_cache --dataset.repo_id=local/aloha_transfer_cube --dataset.root=${ALOHA_OUT:-outputs/aloha}/data \
  --output_dir=$D/train --job_name=baat_$NAME --seed=${SEED:-1000} --steps=2000 --save_freq=2000 --log_freq=100 --batch_size=64 \
  --num_workers=1 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu --policy.push_to_hub=false \
  --policy.optimizer_lr=${LR:-1e-3} ${POLICY_FLAGS:-} > $D/train.log 2>&1
t2=$(date +%s); echo "train_s $((t2-t1))" >> $D/timings.txt
