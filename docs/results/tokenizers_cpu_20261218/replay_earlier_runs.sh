#!/usr/bin/env bash
# Replay SR (strict and within 8 more steps, 3 demos per task) of the s5 BAAT tokenizers and FAST seed 1001:
# the harness's replay stage command, for runs made before the stage existed.
cd /work/main
export OMP_NUM_THREADS=1
for s in 1000 1001; do
  .venv/bin/python -m lerobot_baat.benchmark.replay_sr --tokenizer=outputs/s5/compare/runs/baat/seed$s/tokenizer/tokenizer \
    --dataset_root=outputs/s5/data --repo_id=local/metaworld_cpu --max_episodes_per_task=3 --tail_steps=8 --out=outputs/s8/replay_baat_s$s.json
done
.venv/bin/python -m lerobot_baat.benchmark.replay_sr --tokenizer=outputs/s5/fast/runs/baat_fast/seed1001/tokenizer/tokenizer \
  --dataset_root=outputs/s5/data --repo_id=local/metaworld_cpu --max_episodes_per_task=3 --tail_steps=8 --out=outputs/s8/replay_fast_s1001.json
