# BAAT tokenizer for ALOHA transfer-cube (state, 14-D absolute joint targets), CPU preset (2 cores). Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_aloha_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
# The MetaWorld CPU preset's model (configs/tokenizer_cpu.yaml: MLP backbone at width 256, code-only share 0.5,
# 1-step deterministic decoding, residual anchor off, history dropout 0.1), with two ALOHA choices:
# - matching_increments: true: joint targets are positions, so the matching space is their increments;
# - 3000 steps (~8 min on a loaded 2-core machine).
# Measured on 30 IK-scripted demos (README "ALOHA", docs/results/aloha/run3_unimodal_demos/): held-out MSE 2.1e-4
# and replay 10/10 with the executed history, where the previous preset (2+2 attention layers at width 128,
# 10-step diffusion decoding, residual anchor on every dim but the last, 800 steps) replayed 3/10: with the
# true history 10/10, i.e. its decoding errors compounded through the executed history.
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
  d_model: 256
  encoder_layers: 2
  decoder_layers: 2
  n_heads: 4
  dropout: 0.0
  num_pairs: 32
  matching_increments: true
  residual_dims: []
  code_only_fraction: 0.5
  history_dropout: 0.1
  num_inference_steps: 1
