# OAT tokenizer (type oat), smoke preset: proves the plumbing in seconds (not a useful tokenizer). Same
# structure as configs/tokenizer_oat_cpu.yaml, the sizes of configs/tokenizer_smoke.yaml.
steps: 60
batch_size: 64
lr: 0.002
warmup_steps: 10
save_freq: 30
log_freq: 20
tokenizer:
  type: oat
  dim_model: 64
  n_encoder_layers: 1
  n_decoder_layers: 1
  n_heads: 4
  dropout: 0.0
