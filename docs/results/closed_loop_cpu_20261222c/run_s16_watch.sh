#!/usr/bin/env bash
# Session 16: no time for a third new seed: stop seed 1005's commands as they start; once chain B is done with seed
# 1004, evaluate BAAT at 16 of 20 on seeds 1003 and 1004 (run_s15_seed1002.sh's baat_exec16 row).
L=/work/main/outputs/s16/run.log
( while ! grep -q "ALL DONE" $L; do pkill -f "seed1005|_s1005" ; sleep 2; done ) &
until grep -q "act_exec8 1004 rc=" $L; do sleep 20; done
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 TOKENIZERS_PARALLELISM=false MUJOCO_GL=egl
SNAP=/work/snap16; cd $SNAP; export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP
O=/work/main/outputs/s16
for S in 1003 1004; do
  until grep -q "baat train $S rc=" $L; do sleep 20; done
  lerobot-eval --policy.path=$O/seed$S/runs/baat/train/checkpoints/last/pretrained_model \
    --policy.device=cpu --policy.n_action_steps=16 --env.type=metaworld_state --env.task=mt50 \
    --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 \
    --output_dir=$O/baat_exec16/seed$S/eval > $O/seed$S/logs/baat_exec16.log 2>&1
  echo "baat_exec16 $S rc=$? $(date)"
done
wait
echo "WATCH DONE $(date)"
