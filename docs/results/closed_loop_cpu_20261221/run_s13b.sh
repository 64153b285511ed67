#!/usr/bin/env bash
# session 13 (2026-12-21): the second training seed (1001) of run_s13.sh's 6000-step baat / act pair, the same
# command at seed 1001, started beside run_s13.sh at nice 19, so that it takes the cores as run_s13.sh's jobs free
# them (one torch thread per job). Pairs with session 9's 3000-step runs at seed 1001 (outputs/s9/side_s1001).
# `nice` alone does not do that where the kernel groups processes by session (autogroup: a setsid-started script
# gets its own group, which the scheduler shares the CPU with as an equal): the group's own nice is what counts.
# (As run, the group's nice was set by hand 1.5 minutes in, `echo 19 > /proc/<pid>/autogroup`; the line below
# does the same from the start.) Also as run: the baat pipeline's training was paused (SIGSTOP) 12 minutes in and
# resumed (SIGCONT) once run_s13.sh's cross-task row had finished, so that the longer act pipeline took the first
# core to come free (the whole schedule ends sooner). A pause changes no result: every step is the same computation.
set -uo pipefail
export PYTHONPATH=/work/snap2 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s13
S9=/work/main/outputs/s9
echo 19 > /proc/self/autogroup 2>/dev/null || echo "autogroup nice not set"
date
nice -n 19 $B/python scripts/compare_metaworld.py --dataset-root $S9/data --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1001 --steps 6000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 \
  --out $O/steps6000_s1001 --methods baat,act --baat-tokenizer $S9/tok/seed1001/tokenizer \
  --replay-episodes-per-task 0 > $O/steps6000_s1001.log 2>&1
echo "steps6000 s1001 rc=$? $(date)"
