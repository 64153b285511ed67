#!/usr/bin/env bash
# session 12 (2026-12-21): the second training seed (1001) of two ablation rows (issue 9), Table V's lambda 0
# (baat_noalign) and Table VI's pointwise L2 pairs (baat_pair_l2), one harness invocation with both pipelines at
# once (each its own tokenizer, replay, policy, evaluation, latency), on session 9's data in session 9's venv,
# so each pairs episode by episode with the baat row of outputs/s9/side_s1001 (the preset at seed 1001).
# Starts once run_s12_ema.sh has finished (one torch thread per job; two jobs on the two cores).
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s12
S9=/work/main/outputs/s9
until [[ $(grep -c "^ema 100[01] rc=" $O/run.log) == 2 ]]; do sleep 30; done
date
$B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1001 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 \
  --out $O/abl_s1001 --methods baat_noalign,baat_pair_l2 > $O/abl_s1001.log 2>&1
echo "abl rc=$? $(date)"
