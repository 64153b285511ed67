# BAAT tokenizer, paper sizes (GPU), for MetaWorld: the dataclass defaults (H=20, L=16, width 512, M=4, FSQ
# (8,5,5,5), lambda_align=0.1, 4+4 layers, diffusion decoder, batch 256) with the paper's step budget.
steps: 20000
warmup_steps: 1000
save_freq: 5000
log_freq: 200
tokenizer:
  # MetaWorld's actions are velocity commands, already motion increments: match on the actions themselves.
  matching_increments: false
