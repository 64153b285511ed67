#!/usr/bin/env bash
# session 9 (2026-12-21): the side-by-side closed-loop run, one harness invocation per training seed (both at
# once), every row trained and evaluated today in this venv (torch 2.11.0+cu130): baat and act (today's
# baselines), baat_nested (tokenizer + nested dropout, trained by run.sh with the harness's flags) and
# baat_hlgauss (baat's tokenizer, policy on HL-Gauss targets); 3000 steps at batch 64, tuned lrs, eval seeds 1000-1009.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s9
while pgrep -f "lerobot-baat-train-tokenizer" > /dev/null; do sleep 20; done
date
side() {  # seed
  $B/python scripts/compare_metaworld.py --dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 \
    --preset cpu --seeds $1 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
    --out $O/side_s$1 --methods baat,baat_nested,baat_hlgauss,act \
    --baat-tokenizer $O/tok/seed$1/tokenizer --baat-nested-tokenizer $O/tok_nd/seed$1/tokenizer > $O/side_s$1.log 2>&1
  echo "side $1 rc=$? $(date)"
}
side 1000 & side 1001 & wait
