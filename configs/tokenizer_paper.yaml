# BAAT tokenizer, paper sizes (GPU): H=20, L=16, D=512, M=4, FSQ (8,5,5,5), lambda_align=0.1,
# 4+4 layers, diffusion decoder. Batch 256 Soft-DTW pairs per step.
steps: 20000
batch_size: 256
lr: 0.0003
warmup_steps: 1000
save_freq: 5000
log_freq: 200
tokenizer:
  matching_increments: false
