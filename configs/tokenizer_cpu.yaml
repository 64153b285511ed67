# BAAT tokenizer, CPU preset (2-core machine), for MetaWorld-state. Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
# The paper's code (L=16 slots x M=4 factors, FSQ levels 8,5,5,5), Soft-DTW alignment at lambda 0.1 and a
# history-conditioned diffusion decoder, sized for a CPU; each override below is a measured choice
# (scripts/benchmark_reconstruction.py and the closed-loop runs; numbers in CHANGELOG.md and docs/benchmarks.md):
# - backbone mlp at width 256: one token per chunk, several times cheaper per step than 2+2 transformer
#   layers at width 128, so the budget buys more steps and a lower held-out MSE at equal wall time.
# - code_only_fraction 0.5 + num_inference_steps 1: half of each batch trains the x = 0, t = T-1 input that
#   deterministic decoding starts from; decoding returns that one-step clean prediction.
# - residual_dims []: MetaWorld's actions are velocity commands, not position targets; anchoring them on
#   a_{t-1} raised the MSE and copies a replayed chunk's error into the next one.
# - history_dropout 0.1 trains the no-history path every episode's first chunk takes (no MSE cost).
# - steps 6000: twice the steps lowered the MSE and left the policy's success level.
# MetaWorld actions are velocity commands, so the matching space is the actions themselves.
steps: 6000
batch_size: 128
lr: 0.002
warmup_steps: 100
min_lr_ratio: 0.0
save_freq: 2000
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
  matching_increments: false
  residual_dims: []
  code_only_fraction: 0.5
  history_dropout: 0.1
  num_inference_steps: 1
