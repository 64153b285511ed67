# BAAT policy, paper sizes (GPU): AR transformer 4 x 512, H=20 with 16 executed, batch 256.
steps: 100000
batch_size: 256
num_workers: 8
log_freq: 200
save_freq: 20000
policy:
  type: baat
  push_to_hub: false
