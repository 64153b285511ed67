#!/usr/bin/env bash
# Session 15, a third training seed (1002) on session 14's data, beside the end of run_s15_sched.sh: the BAAT
# tokenizer with session 9's command (run_s14_prep.sh's, seed 1002), BAAT and ACT trained with the harness's exact
# lerobot-train commands (outputs/s14/actloss_s1001/commands.txt with the seed and paths changed), then evaluated with
# run_s15_sched.sh's lerobot-eval command: chain A tokenizer -> BAAT -> every step -> 16 of 20; chain B ACT ->
# temporal ensembling every step -> 16 of 20 -> 8 of 20. The checkpoints land where the summarize script reads seed
# 1002 (outputs/s15/seed1002/runs/{baat,act}/seed1002).
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap15}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
S=1002
D=/work/main/outputs/s14/data
O=/work/main/outputs/s15
R=$O/seed$S/runs
mkdir -p $R $O/seed$S/logs
common="--dataset.repo_id=local/metaworld_cpu --dataset.root=$D --seed=$S --steps=3000 --batch_size=64 --num_workers=0 --log_freq=150 --save_freq=3000 --env_eval_freq=0 --wandb.enable=false --policy.device=cpu --policy.push_to_hub=false"
ev() {  # row method n_action_steps extra-flags...
  local row=$1 method=$2 steps=$3; shift 3
  lerobot-eval --policy.path=$R/$method/seed$S/train/checkpoints/last/pretrained_model \
    --policy.device=cpu --policy.n_action_steps=$steps "$@" --env.type=metaworld_state --env.task=mt50 \
    --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/$row/seed$S/eval > $O/${row}_s$S.log 2>&1
  echo "$row $S rc=$? $(date)"
}
chain_baat() {
  lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
    --dataset.root=$D --output_dir=$O/seed$S/tok --seed=$S --device=cpu --tokenizer.align_weight=0.1 > $O/seed$S/logs/tok.log 2>&1
  echo "tok rc=$? $(date)"
  lerobot-train --config_path=$SNAP/configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=$O/seed$S/tok/tokenizer \
    --policy.token_cache_dir=$R/baat/seed$S/token_cache --output_dir=$R/baat/seed$S/train --job_name=baat_s$S $common \
    --policy.optimizer_lr=0.01 --policy.scheduler_warmup_steps=200 > $O/seed$S/logs/baat_train.log 2>&1
  echo "baat train rc=$? $(date)"
  ev baat_exec1 baat 1
  ev baat_exec16 baat 16
}
chain_act() {
  lerobot-train --policy.type=act --policy.dim_model=128 --policy.n_heads=4 --policy.dim_feedforward=512 \
    --policy.n_encoder_layers=2 --policy.n_decoder_layers=1 --policy.use_vae=true --policy.latent_dim=32 \
    --policy.n_vae_encoder_layers=2 --policy.chunk_size=20 --policy.n_action_steps=16 --policy.dropout=0.0 \
    --policy.pretrained_backbone_weights=null \
    '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}' \
    --output_dir=$R/act/seed$S/train --job_name=act_s$S $common --policy.optimizer_lr=0.0003 > $O/seed$S/logs/act_train.log 2>&1
  echo "act train rc=$? $(date)"
  ev act_te act 1 --policy.temporal_ensemble_coeff=0.01
  ev act_exec16 act 16
  ev act_exec8 act 8
}
date
chain_baat & chain_act & wait
date
