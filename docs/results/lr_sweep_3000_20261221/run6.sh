#!/usr/bin/env bash
# session 10: ACT's 3e-4 point of run5.sh's learning-rate re-check, run now beside it as its own sweep
# invocation (same settings), so that the two ACT points do not run one after the other at the end; run5's own
# act 3e-4 pipeline is stopped when it starts (the watcher below), so its sweep.md lists that point as failed.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s9
(while pgrep -f "outputs/s10/run5.sh" > /dev/null; do
   pkill -f "outputs/s10/sweep/runs/act_lr0.0003/" && echo "stopped run5's act 3e-4 $(date)"; sleep 10; done) &
$B/python scripts/sweep_lr_metaworld.py --dataset-root $O/data --repo-id local/metaworld_cpu --tasks mt50 --preset cpu \
  --seeds 1000 --steps 3000 --batch-size 64 --eval-episodes 3 --eval-seed 2000 --jobs 1 --out /work/main/outputs/s10/sweep_act3e-4 \
  --replay-episodes-per-task 0 --baat-tokenizer $O/tok/seed1000/tokenizer --grid act=3e-4 > /work/main/outputs/s10/sweep_act3e-4.log 2>&1
echo "sweep act 3e-4 rc=$? $(date)"
wait
