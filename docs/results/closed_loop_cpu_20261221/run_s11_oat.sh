#!/usr/bin/env bash
# session 11 (2026-12-21): OAT's second training seed (1001) on session 9's data (outputs/s9/data), in the same
# venv as session 9's baat / act rows, so it pairs with their seed-1001 runs episode by episode. The tokenizer is
# the harness's own command (its dry run) with 2 torch threads (its cost: ~10x BAAT's per step); then the harness
# with --baat-oat-tokenizer (policy, eval, latency, replay at 1 thread as every row).
set -uo pipefail
export PYTHONPATH=/work/snap2 MKL_NUM_THREADS=2 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
cd /work/snap2
B=/work/main/.venv/bin
O=/work/main/outputs/s11
D=/work/main/outputs/s9/data
date
[[ -f $O/tok_oat/seed1001/tokenizer/config.json ]] || OMP_NUM_THREADS=2 $B/lerobot-baat-train-tokenizer --config_path=/work/snap2/configs/tokenizer_oat_cpu.yaml \
  --dataset.repo_id=local/metaworld_cpu --dataset.root=$D --output_dir=$O/tok_oat/seed1001 --seed=1001 --device=cpu > $O/tok_oat_s1001.log 2>&1
echo "tok rc=$? $(date)"
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $B/python scripts/compare_metaworld.py --dataset-root $D --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --seeds 1001 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 1 \
  --out $O/oat_s1001 --methods baat_oat --baat-oat-tokenizer $O/tok_oat/seed1001/tokenizer > $O/oat_s1001.log 2>&1
echo "oat rc=$? $(date)"
