#!/usr/bin/env bash
# session 12 (2026-12-21): after run_s12_abl.sh, the seed-1001 runs of four more ablation rows (issue 9): Table V's
# lambda 0.3 and 0.03, Table VII's flow-matching decoder and our Soft-DTW divergence pair cost, one harness
# invocation, two pipelines at a time, on session 9's data in session 9's venv (pairs with outputs/s9/side_s1001's baat).
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s12
S9=/work/main/outputs/s9
date
$B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1001 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 \
  --out $O/abl2_s1001 --methods baat_align0p3,baat_dec_flow,baat_align0p03,baat_pair_divergence --resume >> $O/abl2_s1001.log 2>&1
echo "abl2 rc=$? $(date)"
# (First started with baat_pair_cross_task as a fifth row; stopped 12 min in, once both tokenizers were written, when the
# host's slower pace meant a third round would not finish in the session; restarted as above, --resume reusing them.)
