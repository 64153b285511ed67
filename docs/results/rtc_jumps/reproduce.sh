#!/usr/bin/env bash
# Closed-loop boundary jumps of a BAAT checkpoint with a simulated inference delay, real-time chunking on and off
# (scripts/benchmark_boundary_jumps.py): one recording, BAAT seed 1000 through the comparison harness (cpu
# preset, lr 1e-2, 3000 steps at batch 64, 16 of 20), then 8 tasks x 3 episodes (seeds 1000-1002) per variant.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/rtc_jumps
record_mt50_demos "$OUT/data"
python scripts/compare_metaworld.py --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --tasks mt50 \
  --preset cpu --methods baat --seeds 1000 --steps 3000 --batch-size 64 --eval-episodes 10 --eval-seed 1000 \
  --replay-episodes-per-task 0 --jobs 1 --out "$OUT/compare" --resume
jumps() {  # jumps NAME FLAGS...: one benchmark_boundary_jumps.py run into $OUT/NAME
  local name="$1"; shift
  python scripts/benchmark_boundary_jumps.py \
    --policy-path "$OUT/compare/runs/baat/seed1000/train/checkpoints/last/pretrained_model" \
    --dataset-root "$OUT/data" --repo-id local/metaworld_cpu --episodes 3 \
    --tasks reach-v3,drawer-close-v3,drawer-open-v3,door-open-v3,button-press-v3,window-open-v3,pick-place-v3,coffee-push-v3 \
    --out "$OUT/$name" "$@"
}
jumps sync --variants executed
jumps d2 --delay 2 --delay-variants off,rtc
jumps d3 --delay 3 --delay-variants off,rtc,rtc_executed
jumps d4 --delay 4 --delay-variants off,rtc
jumps d3_replan12 --delay 3 --replan 12 --delay-variants off,rtc
jumps d3_junction --delay 3 --delay-variants rtc --rtc-history junction
jumps d3_steps5 --delay 3 --decoder-steps 5 --delay-variants off,rtc
