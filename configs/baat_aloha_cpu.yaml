# BAAT policy on ALOHA transfer-cube (state), CPU preset (2 cores). Stage 2 only: pass the tokenizer trained
# with configs/tokenizer_aloha_cpu.yaml as --policy.tokenizer_path. Used by scripts/quickstart.sh --embodiment
# aloha --preset cpu and by the comparison harness on ALOHA datasets:
#   lerobot-train --config_path=configs/baat_aloha_cpu.yaml --policy.tokenizer_path=TOK \
#     --dataset.repo_id=ID --dataset.root=DIR --output_dir=OUT
# The MetaWorld CPU policy at ACT's budget on this task (2000 steps, batch 64) with two measured choices
# (docs/results/aloha/run3_unimodal_demos/, 2 seeds x 40 episodes each): lr 1e-3 (tuning seeds 2000-2019:
# 15/20 vs 11/20 at 3e-3 and 13/20 at 1e-2) and dropout 0.0, as ACT's recipe here (pooled 72/80 vs 63/80 at 0.1).
steps: 2000
batch_size: 64
num_workers: 1
log_freq: 100
save_freq: 2000
env_eval_freq: 0
policy:
  type: baat
  device: cpu
  push_to_hub: false
  n_action_steps: 16
  dim_model: 128
  n_layers: 2
  n_heads: 4
  dim_feedforward: 512
  dropout: 0.0
  optimizer_lr: 0.001
  scheduler_warmup_steps: 200
