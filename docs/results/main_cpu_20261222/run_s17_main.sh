#!/usr/bin/env bash
# Session 17: the README's main job on the CPU preset that now replans every step (commit "MetaWorld CPU preset
# replans every step"): scripts/main.sh's environment and its quickstart.sh call, from a snapshot worktree whose .venv
# is the main checkout's (main.sh's only other step, setup_venv.sh, would reinstall the package from the snapshot).
SNAP=/work/snap17; cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHON=$SNAP/.venv/bin/python PYTHONPATH=$SNAP OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
date
bash scripts/quickstart.sh --preset cpu --out /work/main/outputs/s17/main
echo "MAIN rc=$? $(date)"
