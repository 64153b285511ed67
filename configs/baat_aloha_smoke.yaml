# BAAT policy on ALOHA, smoke preset: a few dozen steps to prove the plumbing (not a useful policy).
steps: 40
batch_size: 32
num_workers: 0
log_freq: 10
save_freq: 40
env_eval_freq: 0
policy:
  type: baat
  device: cpu
  push_to_hub: false
  dim_model: 64
  n_layers: 1
  n_heads: 4
  dim_feedforward: 128
  dropout: 0.0
  optimizer_lr: 0.001
  scheduler_warmup_steps: 5
