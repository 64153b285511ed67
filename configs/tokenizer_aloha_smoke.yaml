# BAAT tokenizer for ALOHA transfer-cube, smoke preset: proves the plumbing in seconds (not a useful tokenizer).
# configs/tokenizer_smoke.yaml's sizes with configs/tokenizer_aloha_cpu.yaml's ALOHA choice: matching on increments
# (the default; joint targets are positions, so the matching space is their increments). Used by
# scripts/quickstart.sh --embodiment aloha --preset smoke and scripts/compare_metaworld.py --preset smoke.
steps: 60
batch_size: 64
lr: 0.002
warmup_steps: 10
save_freq: 30
log_freq: 20
tokenizer:
  backbone: mlp
  dim_model: 64
  n_encoder_layers: 1
  n_decoder_layers: 1
  n_heads: 4
  dropout: 0.0
  num_pairs: 16
  residual_dims: []
  code_only_fraction: 0.5
  history_dropout: 0.1
  num_inference_steps: 1
