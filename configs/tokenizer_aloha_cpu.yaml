# BAAT tokenizer for ALOHA transfer-cube (state, 14-D absolute joint targets), CPU preset (2 cores). Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_aloha_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
# The MetaWorld CPU preset's model (configs/tokenizer_cpu.yaml: MLP backbone at width 256, code-only share 0.5,
# 1-step deterministic decoding, residual anchor off, history dropout 0.1), with two ALOHA choices:
# - matching on increments (the default, not overridden): joint targets are positions;
# - 3000 steps (~8 min on a loaded 2-core machine).
# Why the MLP / 1-step / no-residual model here too: with attention layers, 10-step decoding and a residual
# anchor, decoding errors compounded through the executed history in replay (CHANGELOG.md).
steps: 3000
batch_size: 128
lr: 0.002
warmup_steps: 100
min_lr_ratio: 0.0
save_freq: 3000
log_freq: 200
eval_fraction: 0.05
tokenizer:
  backbone: mlp
  dim_model: 256
  n_encoder_layers: 2
  n_decoder_layers: 2
  n_heads: 4
  dropout: 0.0
  num_pairs: 32
  residual_dims: []
  code_only_fraction: 0.5
  history_dropout: 0.1
  num_inference_steps: 1
