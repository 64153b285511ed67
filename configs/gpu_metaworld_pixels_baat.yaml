# UNTESTED HERE (needs a GPU and the hub). MetaWorld MT50 from pixels, LeRobot's own `metaworld` env type, the
# paper's policy sizes (BAATConfig's defaults), both stages in one run:
#   lerobot-train --config_path=configs/gpu_metaworld_pixels_baat.yaml --output_dir=outputs/baat_mw_pixels
dataset:
  repo_id: lerobot/metaworld_mt50  # LeRobot's MT50 demos: observation.image (480x480 corner2) + the 4-D state
env:
  type: metaworld
  # MT50 as LeRobot's env names it: its four difficulty groups (28 + 11 + 6 + 5 tasks); it knows no "mt50".
  task: easy,medium,hard,very_hard
steps: 100000  # 20K tokenizer steps (tokenizer_steps' default), then 80K policy steps
batch_size: 256  # as the other GPU presets
num_workers: 8  # decoding 256 frames of 480 px per batch: as the other GPU presets
save_freq: 20000  # five checkpoints of the run
env_eval_freq: 20000  # a closed-loop check every save, on LeRobot's env (needs MUJOCO_GL=egl)
policy:
  type: baat
  push_to_hub: false
  # ImageNet features for the trunk (a download); GroupNorm from scratch is the CPU presets' choice.
  pretrained_backbone_weights: ResNet18_Weights.IMAGENET1K_V1
  image_size: 224  # the resolution those weights were trained at: a 7 x 7 map, 49 tokens per frame
  image_random_shift: 8  # DrQ's +-4 px of 84, scaled to 224 and rounded down to keep the crop mild
  tokenizer:
    matching_increments: false  # MetaWorld's actions are already deltas: match them, not their increments
