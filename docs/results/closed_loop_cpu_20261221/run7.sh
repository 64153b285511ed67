#!/usr/bin/env bash
# session 10: BAAT's policy stage at the learning rate the 3000-step re-check picked ($1), on the evaluation seeds
# 1000-1009, training seeds 1000 / 1001, on session 9's tokenizers: the same harness command as run3.sh's baat
# row except --lr-baat, in the same venv, so it pairs with session 9's baat (lr 1e-2) and act rows episode by episode.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s9
LR=$1
side() {  # seed
  $B/python scripts/compare_metaworld.py --dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 \
    --preset cpu --seeds $1 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
    --out /work/main/outputs/s10/baat_lr${LR}_s$1 --methods baat --lr-baat $LR --replay-episodes-per-task 0 \
    --baat-tokenizer $O/tok/seed$1/tokenizer > /work/main/outputs/s10/baat_lr${LR}_s$1.log 2>&1
  echo "baat lr $LR seed $1 rc=$? $(date)"
}
side 1000 & side 1001 & wait
