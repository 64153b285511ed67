# OAT tokenizer (type oat, the paper's OAT baseline), CPU preset for MetaWorld-state: OAT's recipe at BAAT's CPU budget. Use with:
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_oat_cpu.yaml --dataset.repo_id=ID --dataset.root=DIR --output_dir=DIR
# type oat sets OAT's recipe (lerobot_baat/tokenizer/oat_tokenizer.py has each default and its source):
# L=16 register tokens with causal attention among them, FSQ (8,5,5,5), nested dropout k ~ U{1..16}, the
# single-pass decoder, MSE, min-max normalization, no history, no alignment.
# Same steps, batch, lr schedule, width (dim_model 256, 4 heads), layers (2 + 2) and dropout as
# configs/tokenizer_cpu.yaml (BAAT's); the one difference is the default attention backbone (the transformer encoder
# whose register tokens OAT's causal mask needs; BAAT's preset uses the MLP backbone), which makes a step
# several times dearer on a CPU (docs/benchmarks.md has the measured cost).
steps: 6000
batch_size: 128
lr: 0.002
warmup_steps: 100
min_lr_ratio: 0.0
save_freq: 2000
log_freq: 200
eval_fraction: 0.05
tokenizer:
  type: oat
  dim_model: 256
  n_encoder_layers: 2
  n_decoder_layers: 2
  n_heads: 4
  dropout: 0.0
