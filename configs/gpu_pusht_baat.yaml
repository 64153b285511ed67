# UNTESTED HERE (needs a GPU, gym-pusht and the hub). PushT from pixels + agent position.
#   lerobot-train --config_path=configs/gpu_pusht_baat.yaml --output_dir=outputs/baat_pusht
# (lerobot-eval with --eval.use_async_envs=false: gym_pusht is not imported by async workers)
dataset:
  repo_id: lerobot/pusht
env:
  type: pusht
steps: 100000
batch_size: 256
num_workers: 8
save_freq: 20000
env_eval_freq: 20000
eval:
  use_async_envs: false
policy:
  type: baat
  push_to_hub: false
  use_task: false
  pretrained_backbone_weights: ResNet18_Weights.IMAGENET1K_V1
  tokenizer:
    residual_dims: []
    matching_dims: [0, 1]
