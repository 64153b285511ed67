#!/usr/bin/env bash
# session 13 (2026-12-21): (1) issue 8: is the policy under-trained? baat and act side by side at twice the step
# budget (6000 steps, batch 64, each at its tuned lr), training seed 1000, one harness invocation with both
# pipelines at once, on session 9's data and BAAT tokenizer, so each row pairs episode by episode with session 9's
# 3000-step run of the same method and seed (outputs/s9/side_s1000) and with the other method.
# (2) issue 9: the last ablation row without a second seed, VI's cross-task pairs (baat_pair_cross_task) at seed
# 1001, started on the core that baat's 6000-step pipeline frees (waits for its latency stage).
# One torch thread per job; two jobs on the two cores.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s13
S9=/work/main/outputs/s9
date
$B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1000 --steps 6000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 \
  --out $O/steps6000_s1000 --methods baat,act --baat-tokenizer $S9/tok/seed1000/tokenizer \
  --replay-episodes-per-task 0 > $O/steps6000_s1000.log 2>&1 &
until [[ -f $O/steps6000_s1000/runs/baat/seed1000/stages/latency.json ]]; do sleep 30; done
echo "baat 6000 done $(date)"
$B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1001 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
  --out $O/abl3_s1001 --methods baat_pair_cross_task > $O/abl3_s1001.log 2>&1
echo "abl3 rc=$? $(date)"
wait
echo "steps6000 done $(date)"
