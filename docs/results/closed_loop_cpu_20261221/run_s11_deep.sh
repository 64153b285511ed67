#!/usr/bin/env bash
# session 11 (2026-12-21): baat_deep (baat's policy with 4 AR layers instead of the cpu preset's 2, on session 9's
# BAAT tokenizers) for training seeds 1000 / 1001 on session 9's data, in session 9's venv, so it pairs with the
# baat / act rows of outputs/s9/side_s* episode by episode. No replay stage: the tokenizer is baat's, replayed there.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s11
S9=/work/main/outputs/s9
date
deep() {  # seed
  $B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
    --preset cpu --seeds $1 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
    --out $O/deep_s$1 --methods baat_deep --baat-tokenizer $S9/tok/seed$1/tokenizer --replay-episodes-per-task 0 > $O/deep_s$1.log 2>&1
  echo "deep $1 rc=$? $(date)"
}
# seed 1000 at once (beside OAT's tokenizer), seed 1001 once that tokenizer has finished
deep 1000 &
while pgrep -f "lerobot-baat-train-tokenizer" > /dev/null; do sleep 20; done
deep 1001 & wait
