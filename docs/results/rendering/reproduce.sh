#!/usr/bin/env bash
# Where the time of a pixel MetaWorld step goes (LeRobot's own MetaworldEnv, 480x480 corner2 frames) and what
# each cheaper render setting would change in the frames: scripts/benchmark_rendering.py on push-v3.
# Writes outputs/rendering/rendering.json.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/reproduce_env.sh
python scripts/benchmark_rendering.py --task=push-v3 --frames=10 --out=outputs/rendering/rendering.json
