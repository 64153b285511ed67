#!/usr/bin/env bash
# Session 17 (2026-12-22, session 16's host and recording, outputs/s16/data): two more training seeds of session 16's
# comparison, exactly its commands (run_s16_seeds.sh with SEEDS="1006 1007"): BAAT every step against ACT with temporal
# ensembling and ACT at 8 of 20. Ran beside scripts/main.sh's quickstart (run_s17_main.sh).
SEEDS="1006 1007" SNAP=/work/snap17 bash /work/main/docs/results/closed_loop_cpu_20261222c/run_s16_seeds.sh
