# BAAT policy on ALOHA transfer-cube (state), CPU preset (2 cores). Stage 2 only: pass the tokenizer trained
# with configs/tokenizer_aloha_cpu.yaml as --policy.tokenizer_path. Used by scripts/quickstart.sh --embodiment
# aloha --preset cpu and by the comparison harness on ALOHA datasets:
#   lerobot-train --config_path=configs/baat_aloha_cpu.yaml --policy.tokenizer_path=TOK \
#     --dataset.repo_id=ID --dataset.root=DIR --output_dir=OUT
# The MetaWorld CPU policy at ACT's budget on this task (2000 steps, batch 64), with lr 1e-3 and dropout 0.0,
# each the better of the values measured on ALOHA (CHANGELOG.md has the numbers).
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
  dim_model: 128
  n_layers: 2
  n_heads: 4
  dim_feedforward: 512
  dropout: 0.0
  optimizer_lr: 0.001
  scheduler_warmup_steps: 200
