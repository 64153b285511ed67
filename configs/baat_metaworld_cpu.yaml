# BAAT policy on MetaWorld-state, CPU preset (2 cores). Stage 2 only: pass the tokenizer trained with
# configs/tokenizer_cpu.yaml as --policy.tokenizer_path. Used by scripts/quickstart.sh --preset cpu:
#   lerobot-train --config_path=configs/baat_metaworld_cpu.yaml --policy.tokenizer_path=TOK \
#     --dataset.repo_id=ID --dataset.root=DIR --output_dir=OUT
steps: 5000
batch_size: 64
num_workers: 1
log_freq: 200
save_freq: 2500
env_eval_freq: 0
policy:
  type: baat
  device: cpu
  push_to_hub: false
  # 1 (replan every control step, decoding each chunk from the action just executed) since 2026-12-22: +7.9 +- 0.8
  # MT50 points over 16 of 20 across five training seeds, every seed positive (README "Result (2026-12-22, session 16)");
  # 16 of 20 is the paper's schedule (the policy's default, and configs/baat_metaworld_paper.yaml's): --policy.n_action_steps=16
  n_action_steps: 1
  dim_model: 128
  n_layers: 2
  n_heads: 4
  dim_feedforward: 512
  dropout: 0.0  # 0.1 until 2026-12-15: MT50 49.8% -> 55.0% at 0.0 (seed 1000), ALOHA 63/80 -> 72/80
  optimizer_lr: 0.001
  scheduler_warmup_steps: 200
