#!/usr/bin/env bash
# Cross-task retrieval in Z_q (the paper's Fig. 3) with the cpu preset tokenizer: one recording, the tokenizer
# as the comparison harness trains it for seed 1000, then scripts/figure_retrieval.py (500 random query chunks;
# the figure's three query tasks). Writes outputs/retrieval/figure/retrieval.md/.json/.png.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/retrieval
record_mt50_demos "$OUT/data"
if [[ ! -f "$OUT/tokenizer/tokenizer/config.json" ]]; then
  lerobot-baat-train-tokenizer --config_path=configs/tokenizer_cpu.yaml --dataset.repo_id=local/metaworld_cpu \
    --dataset.root="$OUT/data" --output_dir="$OUT/tokenizer" --seed=1000 --device=cpu --tokenizer.align_weight=0.1
fi
python scripts/figure_retrieval.py --tokenizer "$OUT/tokenizer/tokenizer" --dataset-root "$OUT/data" \
  --repo-id local/metaworld_cpu --out "$OUT/figure"
