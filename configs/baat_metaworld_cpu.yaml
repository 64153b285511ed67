# BAAT policy on MetaWorld-state, CPU preset (2 cores). Stage 2 only: pass the tokenizer trained with
# configs/tokenizer_cpu.yaml as --policy.tokenizer_path. Used by scripts/quickstart.sh --preset cpu:
#   lerobot-train --config_path=configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=TOK \
#     --dataset.repo_id=ID --dataset.root=DIR --output_dir=OUT
steps: 5000
batch_size: 64
num_workers: 1
log_freq: 200
save_freq: 2500
env_eval_freq: 0
policy:
  type: baat
  device: cpu
  push_to_hub: false
  # Replan every control step, decoding each chunk from the action just executed: better than the paper's
  # 16 of 20 on every training seed measured (docs/benchmarks.md). --policy.n_action_steps=16 is the paper's
  # (the comparison harness's baat_exec16 row evaluates it on baat's checkpoint).
  n_action_steps: 1
  dim_model: 128
  n_layers: 2
  n_heads: 4
  dim_feedforward: 512
  dropout: 0.0  # 0.1 measured lower on both MetaWorld and ALOHA at this budget (CHANGELOG.md)
  optimizer_lr: 0.001
  scheduler_warmup_steps: 200
