#!/usr/bin/env bash
# Session 14 (2026-12-22, fresh machine and venv): the action-space loss row (baat_actloss) beside baat, one
# invocation per training seed (1000, 1001), both at once, on session 9's data recipe and tokenizer commands
# re-run here (run_s14_prep.sh; the tokenizers came out close to session 9's, not bit-identical, so baat is re-run). From a snapshot worktree of the commit named in
# the README (/work/snap3), outputs under /work/main/outputs/s14.
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap3}
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
O=/work/main/outputs/s14
common="--dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 --preset cpu --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --replay-episodes-per-task 0"
date
for S in 1000 1001; do
  python scripts/compare_metaworld.py $common --seeds $S --jobs 1 --out $O/actloss_s$S --methods baat,baat_actloss \
    --baat-tokenizer $O/tok/seed$S/tokenizer > $O/actloss_s$S.log 2>&1 &
done
wait
date
