# BAAT tokenizer, CPU preset (2-core machine), for MetaWorld-state. Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
# The paper's code (L=16 slots x M=4 factors, FSQ levels 8,5,5,5), Soft-DTW alignment at lambda 0.1 and a
# history-conditioned diffusion decoder, sized for a CPU; each choice below is a measured row of
# README "Reconstruction" (scripts/benchmark_reconstruction.py):
# - backbone mlp at width 256: one token per chunk, ~5x cheaper per step than 2+2 transformer layers at
#   width 128, so the budget buys ~5x more steps (held-out MSE 0.049 vs 0.23-0.29 at equal wall time).
# - code_only_fraction 0.5 + num_inference_steps 1: half of each batch trains the x = 0, t = T-1 input that
#   deterministic decoding starts from; decoding returns that one-step clean prediction.
# - residual_dims []: MetaWorld's actions are velocity commands, not position targets; anchoring them on
#   a_{t-1} cost 20% more MSE (0.059 vs 0.049) and copies a replayed chunk's error into the next one.
# - history_dropout 0.1 trains the no-history path every episode's first chunk takes (no MSE cost).
# - smooth_l1_beta 0.1, not 1.0: 1.0 halves the held-out MSE (0.014 / 0.018 vs 0.024 / 0.030, 6000 steps,
#   seeds 1000 / 1001) but BAAT's MT50 success on those tokens drops from 57.0% to 51.6% (2026-12-18, same
#   data, seeds and budget), and replanning every step from 64.8% to 59.4% (2026-12-22, four seeds): the
#   policy, not the MSE, picks. --tokenizer.smooth_l1_beta=1.0 is the fidelity
#   setting. --ema_decay=0.999 and --tokenizer.displacement_weight=0.05 did not help (README "Reconstruction").
# - steps 6000, not 12000: twice the steps cut the held-out MSE by a third (0.033 -> 0.022, four seeds) and left BAAT's
#   every-step MT50 success level (+0.9 ± 1.5 points, 2026-12-23, README "Result (2026-12-23, session 19)").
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
  d_model: 256
  encoder_layers: 2
  decoder_layers: 2
  n_heads: 4
  dropout: 0.0
  num_pairs: 32
  matching_increments: false
  residual_dims: []
  code_only_fraction: 0.5
  history_dropout: 0.1
  num_inference_steps: 1
  smooth_l1_beta: 0.1
