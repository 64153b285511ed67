#!/usr/bin/env bash
# Session 14 prep: session 9's data recipe and BAAT tokenizers, seeds 1000/1001 (fresh machine).
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
export PATH=/work/snap2/.venv/bin:$PATH PYTHONPATH=/work/snap2
O=/work/main/outputs/s14
date
lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=10 --root=$O/data --repo_id=local/metaworld_cpu --episode_length=500 > $O/record.log 2>&1
echo "record rc=$? $(date)"
for S in 1000 1001; do
  ( lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
    --dataset.root=$O/data --output_dir=$O/tok/seed$S --seed=$S --device=cpu --tokenizer.align_weight=0.1 > $O/tok_s$S.log 2>&1; echo "tok $S rc=$? $(date)" ) &
done
wait
date
