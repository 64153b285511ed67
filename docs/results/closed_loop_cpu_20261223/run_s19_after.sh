#!/usr/bin/env bash
# Session 19, after run_s19_tok12k.sh, the 2 cores otherwise idle, from a snapshot of the commit with --prefetch_pairs:
# 1. scripts/benchmark_tokenizer.py: the CPU preset's step with pair selection inline and one batch ahead;
# 2. seed 1005's 12000-step tokenizer again, alone, pairs selected ahead (the default now): wall time, and its weights
#    against run_s19_tok12k.sh's (trained at e6f447b, inline selection);
# 3. replay SR (strict, and within 8 more steps) of the four tokenizers of run_s19_tok12k.sh (150 demos, 3 per task, as
#    scripts/quickstart.sh), two at a time.
#   SNAP=/work/snap19b OUT=/work/main/outputs/s19 bash docs/results/closed_loop_cpu_20261223/run_s19_after.sh
set -uo pipefail
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=${SNAP:-/work/snap19b}
O=${OUT:-/work/main/outputs/s19}
R=/work/main/docs/results/closed_loop_cpu_20261223
cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
date
python scripts/benchmark_tokenizer.py --threads 1 --repeats 5 --skip-paper --out $R/benchmark_tokenizer_idle.md
echo "benchmark rc=$? $(date)"
start=$(date +%s)
lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
  --dataset.root=$O/data --output_dir=$O/seed1005/tok12k_ahead --seed=1005 --device=cpu --steps=12000 \
  > $O/seed1005/tok12k_ahead.log 2>&1
echo "tok12k_ahead rc=$? wall_s=$(( $(date +%s) - start )) $(date)"
python - $O/seed1005/tok12k/tok/tokenizer $O/seed1005/tok12k_ahead/tokenizer <<'PY'
import json, sys
from safetensors.torch import load_file
a, b = (load_file(f"{d}/model.safetensors") for d in sys.argv[1:])
same = sorted(a) == sorted(b) and all(a[k].equal(b[k]) for k in a)
mse = [json.load(open(f"{d}/metrics.json"))["recon_mse_normalized"] for d in sys.argv[1:]]
print(f"weights identical: {same} ({len(a)} tensors); held-out MSE inline {mse[0]!r}, ahead {mse[1]!r}")
PY
replay() { python -m lerobot_baat.benchmark.replay_sr --tokenizer=$O/seed$1/$2/tok/tokenizer --dataset_root=$O/data \
  --repo_id=local/metaworld_cpu --max_episodes_per_task=3 --tail_steps=8 --out=$O/seed$1/$2/replay_sr.json > $O/seed$1/$2/logs/replay.log 2>&1
  echo "replay $1 $2 rc=$? $(date)"; }
(replay 1005 tok6k; replay 1006 tok6k) & (replay 1005 tok12k; replay 1006 tok12k) & wait
echo "ALL DONE $(date)"
