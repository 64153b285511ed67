# BAAT tokenizer for ALOHA transfer-cube (state, 14-D absolute joint targets), CPU preset: the sizes of
# configs/tokenizer_cpu.yaml as of 2026-12-15 17:00 (2+2 transformer layers at width 128, 10-step diffusion
# decoding, residual anchor on every dim but the last), which docs/results/aloha/ measured, pinned here so the
# ALOHA numbers do not move when the MetaWorld preset does. Joint targets are positions, so the matching
# space is their increments (matching_increments: true). Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_aloha_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
steps: 800
batch_size: 128
lr: 0.001
warmup_steps: 100
save_freq: 800
log_freq: 100
eval_fraction: 0.05
tokenizer:
  backbone: attention
  d_model: 128
  encoder_layers: 2
  decoder_layers: 2
  n_heads: 4
  dropout: 0.0
  num_pairs: 32
  matching_increments: true
  residual_dims: null
  code_only_fraction: 0.0
  history_dropout: 0.0
  num_inference_steps: 10
