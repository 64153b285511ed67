#!/usr/bin/env bash
# Session 19, last: seed 1005's 12000-step tokenizer alone on the idle 2 cores with inline pair selection
# (--prefetch_pairs=false), the like-for-like wall time for run_s19_after.sh's 690 s with pairs ahead; and its weights
# against both earlier runs.
#   OUT=/work/main/outputs/s19 bash docs/results/closed_loop_cpu_20261223/run_s19_inline.sh      (from the repo root)
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1
O=${OUT:-/work/main/outputs/s19}
start=$(date +%s)
lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
  --dataset.root=$O/data --output_dir=$O/seed1005/tok12k_inline --seed=1005 --device=cpu --steps=12000 \
  --prefetch_pairs=false > $O/seed1005/tok12k_inline.log 2>&1
echo "tok12k_inline rc=$? wall_s=$(( $(date +%s) - start )) $(date)"
python - $O/seed1005/tok12k_inline/tokenizer $O/seed1005/tok12k_ahead/tokenizer $O/seed1005/tok12k/tok/tokenizer <<'PY'
import sys
from safetensors.torch import load_file
ref, *others = (load_file(f"{d}/model.safetensors") for d in sys.argv[1:])
for d, w in zip(sys.argv[2:], others):
    print(f"{d}: weights identical to the inline run: {sorted(w) == sorted(ref) and all(w[k].equal(ref[k]) for k in ref)}")
PY
