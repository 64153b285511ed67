# UNTESTED HERE (needs a GPU, LIBERO and the hub). The paper's main benchmark: LIBERO-All joint training
# (4 suites, 40 tasks) with the paper's sizes and the two-stage recipe in one run.
#   lerobot-train --config_path=configs/gpu_libero_baat.yaml --output_dir=outputs/baat_libero
#   lerobot-eval --policy.path=outputs/baat_libero/checkpoints/last/pretrained_model --env.type=libero \
#     --env.task=libero_spatial,libero_object,libero_goal,libero_10 --eval.n_episodes=50
dataset:
  repo_id: HuggingFaceVLA/libero
env:
  type: libero
  task: libero_10
steps: 120000
batch_size: 256
num_workers: 8
save_freq: 20000
env_eval_freq: 20000
policy:
  type: baat
  push_to_hub: false
  pretrained_backbone_weights: ResNet18_Weights.IMAGENET1K_V1
