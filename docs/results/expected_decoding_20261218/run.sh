#!/usr/bin/env bash
# decoding=expected on the 2026-12-18 comparison's BAAT checkpoints (s5/compare), the harness's eval command otherwise
set -euo pipefail
cd /work/snap2
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
for seed in 1000 1001; do
  /work/snap2/.venv/bin/lerobot-eval --policy.path=/work/main/outputs/s5/compare/runs/baat/seed$seed/train/checkpoints/last/pretrained_model \
    --policy.device=cpu --env.type=metaworld_state --env.task=mt50 --env.render_mode=null --eval.n_episodes=10 \
    --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 --policy.decoding=expected \
    --output_dir=/work/main/outputs/s7/expected/seed$seed/eval > /work/main/outputs/s7/expected/seed$seed.log 2>&1
done
