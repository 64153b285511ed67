# BAAT from pixels, smoke preset: both stages in one lerobot-train run on a pixel recording of LeRobot's
# MetaWorld features (lerobot-baat-record-metaworld --obs_type=pixels_agent_pos --image_size=64), evaluated by
# lerobot-eval --env.type=metaworld. Proves the plumbing in minutes; not a useful policy. scripts/pixels_smoke.sh.
steps: 150
batch_size: 16
num_workers: 0
log_freq: 50
save_freq: 150
env_eval_freq: 0
policy:
  type: baat
  device: cpu
  push_to_hub: false
  image_size: 64  # the recording's size (pixels_smoke.sh records at 64): the resize only acts on the env's 480 px
  image_random_shift: 4
  vision_backbone: conv4  # the CPU-sized trunk: ResNet-18 costs ~9x more per training step at 64 px
  tokenizer_steps: 100
  dim_model: 64
  n_layers: 1
  n_heads: 4
  dim_feedforward: 128
  dropout: 0.0
  optimizer_lr: 0.001
  optimizer_tokenizer_lr: 0.002
  scheduler_warmup_steps: 5
  tokenizer:
    backbone: mlp
    dim_model: 64
    n_encoder_layers: 1
    n_decoder_layers: 1
    n_heads: 4
    dropout: 0.0
    num_pairs: 16
    matching_increments: false
    residual_dims: []
    code_only_fraction: 0.5
    history_dropout: 0.1
    num_inference_steps: 1
