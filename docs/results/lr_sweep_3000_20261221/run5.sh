#!/usr/bin/env bash
# session 10 (2026-12-21): (1) the baat_hlgauss row of session 9's side-by-side run, added with --resume to the
# same outputs in the same venv (the other rows' stages are reused: same commands); (2) the learning-rate
# re-check at 3000 steps on the tuning seeds 2000-2002 (MT50 x 3 episodes per point), BAAT's policy stage on
# the seed-1000 tokenizer.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s9
date
side() {  # seed
  $B/python scripts/compare_metaworld.py --dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 \
    --preset cpu --seeds $1 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
    --out $O/side_s$1 --methods baat,baat_nested,baat_hlgauss,act \
    --baat-tokenizer $O/tok/seed$1/tokenizer --baat-nested-tokenizer $O/tok_nd/seed$1/tokenizer --resume > /work/main/outputs/s10/side_s$1.log 2>&1
  echo "side $1 rc=$? $(date)"
}
side 1000 & side 1001 & wait
$B/python scripts/sweep_lr_metaworld.py --dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 --preset cpu \
  --seeds 1000 --steps 3000 --batch-size 64 --eval-episodes 3 --eval-seed 2000 --jobs 2 --out /work/main/outputs/s10/sweep \
  --replay-episodes-per-task 0 --baat-tokenizer $O/tok/seed1000/tokenizer --grid act=1e-4,3e-4 --grid baat=1e-3,3e-3,1e-2 > /work/main/outputs/s10/sweep.log 2>&1
echo "sweep rc=$? $(date)"
