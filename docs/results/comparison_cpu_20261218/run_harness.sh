#!/usr/bin/env bash
# session 5: record the cpu dataset, then BAAT (dropout 0, tokenizer trained per seed) vs ACT, 2 seeds, one invocation
set -euo pipefail
export PYTHONPATH=/work/snap OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap
B=/work/main/.venv/bin
O=/work/main/outputs/s5
mkdir -p $O
date
[[ -d $O/data ]] || $B/lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=10 --root=$O/data --repo_id=local/metaworld_cpu --episode_length=500 > $O/record.log 2>&1
date
$B/python scripts/compare_metaworld.py --dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1000,1001 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 \
  --out $O/compare --methods baat,act
date
