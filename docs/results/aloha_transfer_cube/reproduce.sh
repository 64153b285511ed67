#!/usr/bin/env bash
# BAAT and LeRobot's ACT on ALOHA transfer-cube (state): 30 scripted demonstrations, one BAAT tokenizer
# (configs/tokenizer_aloha_cpu.yaml, seed 1000), the comparison harness for training seeds 1000 and 1001
# (2000 steps at batch 64, lerobot-eval 20 episodes on seeds 1000-1019), then every checkpoint again on
# evaluation seeds 2000-2019 (outputs/aloha_transfer_cube/eval2000/<method>_seed<S>/results.md).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/aloha_transfer_cube
if [[ ! -f "$OUT/data/meta/info.json" ]]; then
  lerobot-baat-record-aloha --tasks=transfer_cube --episodes_per_task=30 --root="$OUT/data" \
    --repo_id=local/aloha_transfer_cube --seed=100000
fi
if [[ ! -f "$OUT/tokenizer/tokenizer/config.json" ]]; then
  lerobot-baat-train-tokenizer --config_path=configs/tokenizer_aloha_cpu.yaml --dataset.repo_id=local/aloha_transfer_cube \
    --dataset.root="$OUT/data" --output_dir="$OUT/tokenizer" --seed=1000 --device=cpu
fi
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/aloha_transfer_cube --tasks transfer_cube \
  --preset cpu --methods baat,act --seeds 1000,1001 --eval-seed 1000 --jobs 2 \
  --baat-tokenizer "$OUT/tokenizer/tokenizer" --out "$OUT/compare" --resume
for method in baat act; do
  for seed in 1000 1001; do
    eval_dir="$OUT/eval2000/${method}_seed${seed}"
    if [[ ! -f "$eval_dir/eval_info.json" ]]; then
      lerobot-eval --policy.path="$OUT/compare/runs/$method/seed$seed/train/checkpoints/last/pretrained_model" \
        --policy.device=cpu --env.type=aloha_state --env.task=transfer_cube --env.render_mode=null \
        --eval.n_episodes=20 --eval.batch_size=10 --eval.use_async_envs=false --seed=2000 --output_dir="$eval_dir"
    fi
    python -m lerobot_baat.benchmark.report --embodiment=aloha --eval_dir="$eval_dir" --tasks=transfer_cube \
      --out_dir="$eval_dir" --method="$method" --title="$method seed $seed on ALOHA transfer-cube, eval seeds 2000-2019"
  done
done
