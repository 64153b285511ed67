#!/usr/bin/env bash
# usage: run_act.sh [NAME [SEED]]   (defaults: act 1000); writes ${ALOHA_OUT:-outputs/aloha}/NAME
set -e
cd /work/main
NAME=${1:-act}; SEED=${2:-1000}
mkdir -p ${ALOHA_OUT:-outputs/aloha}/$NAME
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
start=$(date +%s)
.venv/bin/lerobot-train --policy.type=act --policy.dim_model=128 --policy.n_heads=4 --policy.dim_feedforward=512 \
  --policy.n_encoder_layers=2 --policy.n_decoder_layers=1 --policy.use_vae=true --policy.latent_dim=32 --policy.n_vae_encoder_layers=2 \
  --policy.chunk_size=20 --policy.n_action_steps=16 --policy.dropout=0.0 --policy.pretrained_backbone_weights=null \
  '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}' \
  --dataset.repo_id=local/aloha_transfer_cube --dataset.root=${ALOHA_OUT:-outputs/aloha}/data \
  --output_dir=${ALOHA_OUT:-outputs/aloha}/$NAME/train --job_name=act_aloha_$NAME --seed=$SEED --steps=2000 --batch_size=64 --num_workers=1 \
  --log_freq=100 --save_freq=2000 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu --policy.push_to_hub=false \
  --policy.optimizer_lr=3e-4 > ${ALOHA_OUT:-outputs/aloha}/$NAME/train.log 2>&1
echo "train_s $(( $(date +%s) - start ))" > ${ALOHA_OUT:-outputs/aloha}/$NAME/timings.txt
