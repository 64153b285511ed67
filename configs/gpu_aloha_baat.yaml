# UNTESTED HERE (needs a GPU, gym-aloha and the hub). ALOHA bimanual transfer-cube (14-D joint targets):
# history residuals on the 12 arm joints, grippers (dims 6 and 13) absolute, as the paper's real robots.
#   lerobot-train --config_path=configs/gpu_aloha_baat.yaml --output_dir=outputs/baat_aloha
dataset:
  repo_id: lerobot/aloha_sim_transfer_cube_human
env:
  type: aloha
  task: AlohaTransferCube-v0
steps: 100000
batch_size: 128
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
    residual_dims: [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]
    matching_dims: [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]
    boundary_weight: 0.1
    overlap_weight: 0.1
