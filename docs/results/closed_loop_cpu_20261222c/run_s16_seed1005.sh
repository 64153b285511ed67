#!/usr/bin/env bash
# Session 16: the time left after seeds 1003/1004 and the CI run: a third new seed, run_s16_seeds.sh with SEEDS=1005.
SEEDS=1005 SNAP=/work/snap16 bash /work/main/docs/results/closed_loop_cpu_20261222c/run_s16_seeds.sh
