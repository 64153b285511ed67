#!/usr/bin/env bash
# session 12 (2026-12-21): baat_ema (baat's policy acting with a weight average, --policy.ema_decay=0.998, on
# session 9's BAAT tokenizers) for training seeds 1000 / 1001 at once (one torch thread each) on session 9's data,
# in session 9's venv, so it pairs with the baat / act rows of outputs/s9/side_s* episode by episode. No replay
# stage: the tokenizer is baat's, replayed there.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s12
S9=/work/main/outputs/s9
date
ema() {  # seed
  $B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
    --preset cpu --seeds $1 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
    --out $O/ema_s$1 --methods baat_ema --baat-tokenizer $S9/tok/seed$1/tokenizer --replay-episodes-per-task 0 > $O/ema_s$1.log 2>&1
  echo "ema $1 rc=$? $(date)"
}
ema 1000 & ema 1001 & wait
