#!/usr/bin/env bash
# Session 17: an eighth training seed in the time left, started while run_s17_seeds.sh finished seed 1007.
SEEDS=1008 SNAP=/work/snap17 bash /work/main/docs/results/closed_loop_cpu_20261222c/run_s16_seeds.sh
