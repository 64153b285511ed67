#!/usr/bin/env bash
# LeRobot 0.6.1's windowed read against the plugin's one-column read, ms per training sample (BAAT's 21-action
# window), on the pixel benchmark's 64 px recording and on the MT50-state recording (each recorded first when
# absent, as their own rows record them). Writes outputs/dataset_reading/{pixels,state}.json.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
OUT=outputs/dataset_reading
PIXELS=outputs/metaworld_pixels/data
if [[ ! -f "$PIXELS/meta/info.json" ]]; then
  lerobot-baat-record-metaworld --obs_type=pixels_agent_pos --image_size=64 --episodes_per_task=10 \
    --tasks=handle-press-v3,coffee-button-v3,handle-press-side-v3,plate-slide-side-v3,door-unlock-v3 \
    --root="$PIXELS" --repo_id=local/metaworld_pixels_cpu --episode_length=500
fi
record_mt50_demos outputs/metaworld_floor/data
python scripts/benchmark_dataset_reading.py --dataset-root "$PIXELS" --repo-id local/metaworld_pixels_cpu \
  --samples 200 --rounds 5 --out "$OUT/pixels.json"
python scripts/benchmark_dataset_reading.py --dataset-root outputs/metaworld_floor/data --repo-id local/metaworld_cpu \
  --samples 200 --rounds 5 --out "$OUT/state.json"
