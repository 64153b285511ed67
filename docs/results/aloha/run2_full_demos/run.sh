#!/usr/bin/env bash
set -e
cd /work/main
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL=egl
mkdir -p outputs/aloha
cp docs/results/aloha/run_act.sh docs/results/aloha/run_baat.sh docs/results/aloha/run_eval.sh outputs/aloha/
t0=$(date +%s)
.venv/bin/lerobot-baat-record-aloha --tasks=transfer_cube --episodes_per_task=30 --root=outputs/aloha/data \
  --repo_id=local/aloha_transfer_cube --seed=100000 > outputs/aloha/record_full.log 2>&1
echo "record_s $(( $(date +%s) - t0 ))" > outputs/aloha/record_timing.txt
mkdir -p outputs/aloha/act
(bash outputs/aloha/run_act.sh && bash outputs/aloha/run_eval.sh outputs/aloha/act) > outputs/aloha/act_pipeline.log 2>&1 &
(bash outputs/aloha/run_baat.sh baat_hd02 --tokenizer.history_dropout=0.2 && bash outputs/aloha/run_eval.sh outputs/aloha/baat_hd02) > outputs/aloha/baat_pipeline.log 2>&1 &
wait
echo done > outputs/aloha/all_done.txt
