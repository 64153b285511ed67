#!/usr/bin/env bash
# BAAT's two levers on the policy's side against BAAT and the one-step MLP floor, on MetaWorld MT50 state, side by
# side in one harness run: baat (greedy, every step); baat_sampled (baat's checkpoints decoding each factor by
# sampling at temperature 1, no retraining); baat_ss (the policy trained with --policy.scheduled_sampling=0.5 on
# baat's tokenizer of the same seed); baat_ss_sampled (both); mlp_bc. One recording, 3000 policy steps at batch 64,
# lerobot-eval MT50 x 10 episodes (seeds 1000-1009) per training seed, three training seeds (SEEDS takes another
# comma list).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/metaworld_levers
record_mt50_demos "$OUT/data"
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods baat,mlp_bc,baat_sampled,baat_ss,baat_ss_sampled --seeds "${SEEDS:-1000,1001,1002}" \
  --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 --jobs 2 --out "$OUT/compare" --resume
