#!/usr/bin/env bash
# Session 17: once run_s17_main.sh is done, its checkpoint (the CPU preset, replanning every step) evaluated again at
# the paper's schedule, 16 of 20, on the same lerobot-eval episodes: the preset change paired within one checkpoint.
until grep -q "MAIN rc=" /work/main/outputs/s17/main.log; do sleep 20; done
SNAP=/work/snap17; cd $SNAP
export PATH=$SNAP/.venv/bin:$PATH PYTHONPATH=$SNAP OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL=egl
M=/work/main/outputs/s17/main
lerobot-eval --policy.path=$M/policy/checkpoints/last/pretrained_model --policy.device=cpu --policy.n_action_steps=16 \
  --env.type=metaworld_state --env.task=mt50 --env.episode_length=500 --env.render_mode=null --eval.n_episodes=10 --eval.batch_size=10 \
  --eval.use_async_envs=false --seed=1000 --output_dir=$M/eval_exec16 > $M/log_eval_exec16.txt 2>&1
echo "EXEC16 rc=$? $(date)"
