# BAAT from pixels on LeRobot's own MetaWorld env, CPU preset (2 cores, software rendering): record, train and
# evaluate one method in about an hour (docs/harness.md has the arithmetic). Stage 2 only: pass the tokenizer
# trained with configs/tokenizer_cpu.yaml --steps=2000 as --policy.tokenizer_path. scripts/quickstart.sh --pixels
# --preset cpu runs it all; by hand (TASKS: the five below):
#   lerobot-baat-record-metaworld --obs_type=pixels_agent_pos --image_size=64 --tasks=$TASKS --episodes_per_task=10 \
#     --repo_id=ID --root=DATA
#   lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --steps=2000 --dataset.repo_id=ID \
#     --dataset.root=DATA --output_dir=TOK
#   lerobot-train --config_path=configs/baat_metaworld_pixels_cpu.yaml --policy.tokenizer_path=TOK/tokenizer \
#     --dataset.repo_id=ID --dataset.root=DATA --output_dir=OUT
#   lerobot-eval --policy.path=OUT/checkpoints/last/pretrained_model --env.type=metaworld --env.task=$TASKS \
#     --eval.n_episodes=5 --eval.batch_size=1 --eval.use_async_envs=false --policy.device=cpu --seed=1000
# Tasks: handle-press-v3,coffee-button-v3,handle-press-side-v3,plate-slide-side-v3,door-unlock-v3, the five with the
# shortest scripted demos (29-50 steps) among those BAAT-state solves on every evaluation episode: a rendered step
# costs ~0.2 s to record and twice that to evaluate (lerobot-eval also renders its videos), and an episode the
# policy fails runs LeRobot's full 500 steps, so short, solvable tasks are what keeps the evaluation in budget.
# Why 10 demos per task: 50 demos (2154 frames) took 377 s to record here, a tenth of the budget.
# A step is ~0.15 s of conv4 trunk and AR policy at batch 32 plus ~0.01 s waiting for data (the plugin has LeRobot
# read each sample's 21-action window from the action column alone: docs/installation.md). So:
steps: 2000  # ~0.17 s each, ~6 min: 28 epochs of the ~2.2K frames; the evaluation, not training, is the budget
batch_size: 32  # sized when LeRobot's read made data cost grow with the batch; not swept on pixels since
num_workers: 1  # the samples are read in a worker while the step trains
log_freq: 100
save_freq: 2000
env_eval_freq: 0
policy:
  type: baat
  device: cpu
  push_to_hub: false
  image_size: 64  # the recording's size; 4 x 4 conv4 tokens, and the peers of the harness are shown the same
  image_random_shift: 4  # DrQ's +-4 px shift (on its 84 px frames); the peers' random crop is set to match it
  vision_backbone: conv4  # ResNet-18 costs ~9x more per training step at 64 px, which this budget cannot pay
  # Replan every control step as the MetaWorld-state cpu preset does (measured better there than 16 of 20); the
  # policy's step is small next to the ~0.4 s render of each evaluated step.
  n_action_steps: 1
  dim_model: 128  # the MetaWorld-state cpu preset's AR policy, so the pixel row differs only in its observations
  n_layers: 2
  n_heads: 4
  dim_feedforward: 512
  dropout: 0.0  # 0.1 measured lower on MetaWorld-state at this budget (CHANGELOG.md)
  optimizer_lr: 0.001  # the state cpu preset's; not swept on pixels
  optimizer_lr_backbone: 0.001  # the trunk is trained from scratch: no pretrained features to protect with a lower lr
  scheduler_warmup_steps: 200  # as the state cpu preset
