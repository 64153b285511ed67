#!/usr/bin/env bash
# Reference codes on MetaWorld MT50 x 10 demonstrations (no BAAT variant): ground-truth replay, per-dim 256-bin
# quantization, PCA-16/32/64 real-valued codes and the Gaussian rate-distortion bound at 159 bits per chunk,
# on the held-out split of configs/tokenizer_cpu.yaml, with replay of the held-out demos and of one training
# demo per task.
set -euo pipefail
cd "$(dirname "$0")/../../.."
bash scripts/setup_venv.sh bench
export PATH="$PWD/.venv/bin:$PATH" OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
OUT=outputs/reconstruction_reference
if [[ ! -f "$OUT/data/meta/info.json" ]]; then
  lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=10 --root="$OUT/data" \
    --repo_id=local/metaworld_cpu --episode_length=500
fi
python scripts/benchmark_reconstruction.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu \
  --out "$OUT/reconstruction" --variants "" --replay-train-per-task 1
