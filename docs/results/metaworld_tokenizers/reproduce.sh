#!/usr/bin/env bash
# The same AR policy recipe (configs/baat_metaworld_cpu.yaml at 16 of 20, lr 1e-2, 3000 steps at batch 64) on
# BAAT, Bin, FAST and OAT tokens, beside LeRobot's ACT, on MetaWorld MT50 state: one recording, then the
# comparison harness for training seeds 1000 and 1001 (lerobot-eval MT50 x 10 episodes, seeds 1000-1009). The
# harness also writes each tokenizer's held-out metrics and replay SR (3 demos per task) and each checkpoint's
# latency (runs/<method>/seed<S>/latency.json). The OAT tokenizer (attention backbone) is the slow stage.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_tokenizers
record_mt50_demos "$OUT/data"
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods baat,act,baat_bin,baat_fast,baat_oat --seeds 1000,1001 --steps 3000 --batch-size 64 \
  --eval-episodes 10 --eval-seed 1000 --jobs 2 --out "$OUT/compare" --resume
