# BAAT tokenizer, CPU preset (2-core machine). Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
# Sizes: 2+2 transformer layers at width 128 (paper: 4+4 at 512). MetaWorld actions are end-effector
# velocity commands, so the matching space is the actions themselves (matching_increments: false).
steps: 1500
batch_size: 128
lr: 0.001
warmup_steps: 100
save_freq: 500
log_freq: 100
eval_fraction: 0.05
tokenizer:
  d_model: 128
  encoder_layers: 2
  decoder_layers: 2
  n_heads: 4
  dropout: 0.0
  num_pairs: 32
  matching_increments: false
