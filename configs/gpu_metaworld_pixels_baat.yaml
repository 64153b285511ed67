# UNTESTED HERE (needs a GPU and the hub). MetaWorld MT50 from pixels, LeRobot's own `metaworld` env type.
#   lerobot-train --config_path=configs/gpu_metaworld_pixels_baat.yaml --output_dir=outputs/baat_mw_pixels
dataset:
  repo_id: lerobot/metaworld_mt50
env:
  type: metaworld
  task: mt50
steps: 100000
batch_size: 256
num_workers: 8
save_freq: 20000
env_eval_freq: 20000
policy:
  type: baat
  push_to_hub: false
  pretrained_backbone_weights: ResNet18_Weights.IMAGENET1K_V1
  tokenizer:
    matching_increments: false
