# The ALOHA tokenizer preset of runs 1-3 (configs/tokenizer_aloha_cpu.yaml until 2026-12-15 21:15), kept here
# so the attention rows of docs/results/aloha/ can be rerun: 2+2 transformer layers at width 128, 10-step
# diffusion decoding, residual anchor on every dim but the last, 800 steps.
#   TOKENIZER_CONFIG=docs/results/aloha/run3_unimodal_demos/tokenizer_attention_800.yaml bash docs/results/aloha/run_baat.sh NAME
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
