#!/usr/bin/env bash
# Session 16 (fresh host), more training seeds for the comparison session 15 left open: BAAT replanning every step
# against ACT with temporal ensembling and ACT at 8 of 20. Session 9's data recipe recorded again here (run_s14_prep.sh's
# command), then per training seed (1003, 1004; 1005 cut for time by run_s16_watch.sh) exactly run_s15_seed1002.sh's commands:
# chain A tokenizer -> BAAT -> every step; chain B ACT -> temporal ensembling every step -> 8 of 20.
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap16}
SEEDS=${SEEDS:-"1003 1004 1005"}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
O=/work/main/outputs/s16
D=$O/data
mkdir -p $O
date
if [ ! -f $D/meta/info.json ]; then
  lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=10 --root=$D --repo_id=local/metaworld_cpu --episode_length=500 > $O/record.log 2>&1
  echo "record rc=$? $(date)"
fi
common() { echo "--dataset.repo_id=local/metaworld_cpu --dataset.root=$D --seed=$1 --steps=3000 --batch_size=64 --num_workers=0 --log_freq=150 --save_freq=3000 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu --policy.push_to_hub=false"; }
ev() {  # seed row method n_action_steps extra-flags...
  local S=$1 row=$2 method=$3 steps=$4; shift 4
  lerobot-eval --policy.path=$O/seed$S/runs/$method/train/checkpoints/last/pretrained_model \
    --policy.device=cpu --policy.n_action_steps=$steps "$@" --env.type=metaworld_state --env.task=mt50 \
    --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/$row/seed$S/eval > $O/seed$S/logs/${row}.log 2>&1
  echo "$row $S rc=$? $(date)"
}
chain_baat() {
  for S in $SEEDS; do
    mkdir -p $O/seed$S/logs
    lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
      --dataset.root=$D --output_dir=$O/seed$S/tok --seed=$S --device=cpu --tokenizer.align_weight=0.1 > $O/seed$S/logs/tok.log 2>&1
    echo "tok $S rc=$? $(date)"
    lerobot-train --config_path=$SNAP/configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$O/seed$S/tok/tokenizer \
      --policy.token_cache_dir=$O/seed$S/runs/baat/token_cache --output_dir=$O/seed$S/runs/baat/train --job_name=baat_s$S $(common $S) \
      --policy.optimizer_lr=0.01 --policy.scheduler_warmup_steps=200 > $O/seed$S/logs/baat_train.log 2>&1
    echo "baat train $S rc=$? $(date)"
    ev $S baat_exec1 baat 1
  done
}
chain_act() {
  for S in $SEEDS; do
    mkdir -p $O/seed$S/logs
    lerobot-train --policy.type=act --policy.dim_model=128 --policy.n_heads=4 --policy.dim_feedforward=512 \
      --policy.n_encoder_layers=2 --policy.n_decoder_layers=1 --policy.use_vae=true --policy.latent_dim=32 \
      --policy.n_vae_encoder_layers=2 --policy.chunk_size=20 --policy.n_action_steps=16 --policy.dropout=0.0 \
      --policy.pretrained_backbone_weights=null \
      '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}' \
      --output_dir=$O/seed$S/runs/act/train --job_name=act_s$S $(common $S) --policy.optimizer_lr=0.0003 > $O/seed$S/logs/act_train.log 2>&1
    echo "act train $S rc=$? $(date)"
    ev $S act_te act 1 --policy.temporal_ensemble_coeff=0.01
    ev $S act_exec8 act 8
  done
}
chain_baat & chain_act & wait
echo "ALL DONE $(date)"
