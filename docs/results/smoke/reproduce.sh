#!/usr/bin/env bash
# The smoke preset: the whole MetaWorld pipeline (record 3 tasks x 3 demos, tokenizer, replay SR, policy,
# lerobot-eval 2 episodes per task, per-task table) in a couple of minutes, from a fresh clone. scripts/main.sh
# runs scripts/setup_venv.sh bench first. Writes outputs/smoke/ (results.md/json/png, commands.txt, timings.txt).
set -euo pipefail
cd "$(dirname "$0")/../../.."
bash scripts/main.sh --preset smoke --out outputs/smoke
