#!/usr/bin/env bash
# Tables V-VIII at cpu scale, one seed (2026-12-18). Run from a checkout at /work/snap (the stamps hold its paths);
# the two Table VIII rows were finished by the session-6 invocation into the same --out and were reused.
set -euo pipefail
cd /work/snap
export PYTHONPATH=/work/snap OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
.venv/bin/python scripts/ablations_metaworld.py --dataset-root /work/main/outputs/s5/data --repo-id local/metaworld_cpu \
    --out /work/main/outputs/s6/abl --preset cpu --jobs 2 --resume --tables V,VI,VII,VIII
