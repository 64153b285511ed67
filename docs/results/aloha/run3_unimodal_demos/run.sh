#!/usr/bin/env bash
# Run 3 (2026-12-15), in the order it was run. Outputs in outputs/aloha3/ (git-ignored).
set -e
cd /work/main
export ALOHA_OUT=outputs/aloha3 OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL=egl
R=docs/results/aloha
.venv/bin/lerobot-baat-record-aloha --tasks=transfer_cube --episodes_per_task=30 --root=$ALOHA_OUT/data \
  --repo_id=local/aloha_transfer_cube --seed=100000
# ACT and the earlier BAAT preset, side by side
bash $R/run_act.sh act 1000 && bash $R/run_eval.sh $ALOHA_OUT/act &
TOKENIZER_CONFIG=$R/run3_unimodal_demos/tokenizer_attention_800.yaml bash $R/run_baat.sh baat_hd02 --tokenizer.history_dropout=0.2 \
  && bash $R/run_eval.sh $ALOHA_OUT/baat_hd02 &
wait
.venv/bin/python scripts/diagnose_closed_loop.py --policy-path $ALOHA_OUT/baat_hd02/train/checkpoints/last/pretrained_model \
  --dataset-root $ALOHA_OUT/data --repo-id local/aloha_transfer_cube --episodes 20 --seed 1000 \
  --variants executed,state_first,none,state_all --out $ALOHA_OUT/baat_hd02/diagnose
# The MLP tokenizer preset (what configs/tokenizer_aloha_cpu.yaml now holds) and the history-noise variant
.venv/bin/lerobot-baat-train-tokenizer --config_path=configs/tokenizer_aloha_cpu.yaml --dataset.repo_id=local/aloha_transfer_cube \
  --dataset.root=$ALOHA_OUT/data --output_dir=$ALOHA_OUT/tok_mlp/tokenizer --seed=1000 --device=cpu
.venv/bin/lerobot-baat-train-tokenizer --config_path=configs/tokenizer_aloha_cpu.yaml --tokenizer.history_noise=0.1 \
  --dataset.repo_id=local/aloha_transfer_cube --dataset.root=$ALOHA_OUT/data --output_dir=$ALOHA_OUT/tok_mlp_hn/tokenizer --seed=1000 --device=cpu
for t in tok_mlp tok_mlp_hn baat_hd02; do for h in executed true none; do
  .venv/bin/python -m lerobot_baat.benchmark.replay_sr --tokenizer=$ALOHA_OUT/$t/tokenizer/tokenizer --dataset_root=$ALOHA_OUT/data \
    --max_episodes_per_task=10 --history=$h --out=$ALOHA_OUT/$t/replay_$h.json
done; done
# BAAT on the MLP tokenizer: two policy seeds, the lr sweep, dropout 0, and the Bin tokenizer under the same AR policy
TOK=$ALOHA_OUT/tok_mlp/tokenizer/tokenizer
TOKENIZER=$TOK bash $R/run_baat.sh baat_mlp && bash $R/run_eval.sh $ALOHA_OUT/baat_mlp
TOKENIZER=$TOK SEED=1001 bash $R/run_baat.sh baat_mlp_s1001 && bash $R/run_eval.sh $ALOHA_OUT/baat_mlp_s1001
bash $R/run_act.sh act_s1001 1001 && bash $R/run_eval.sh $ALOHA_OUT/act_s1001
for lr in 3e-3 1e-2; do TOKENIZER=$TOK LR=$lr bash $R/run_baat.sh baat_mlp_lr$lr && bash $R/run_eval.sh $ALOHA_OUT/baat_mlp_lr$lr; done
.venv/bin/lerobot-baat-train-tokenizer --tokenizer.kind=bin --dataset.repo_id=local/aloha_transfer_cube --dataset.root=$ALOHA_OUT/data \
  --output_dir=$ALOHA_OUT/baat_bin/bin --seed=1000 --device=cpu
TOKENIZER=$ALOHA_OUT/baat_bin/bin/tokenizer bash $R/run_baat.sh baat_bin && bash $R/run_eval.sh $ALOHA_OUT/baat_bin
# dropout 0 (ACT's setting; now configs/baat_aloha_cpu.yaml)
for s in 1000 1001; do n=baat_mlp_do0; [[ $s == 1000 ]] || n=baat_mlp_do0_s$s
  TOKENIZER=$TOK SEED=$s POLICY_FLAGS="--policy.dropout=0.0" bash $R/run_baat.sh $n && bash $R/run_eval.sh $ALOHA_OUT/$n \
    && EVAL_SEED=2000 bash $R/run_eval.sh $ALOHA_OUT/$n; done
# The second evaluation set (tuning seeds) for every policy:
for d in act act_s1001 baat_mlp baat_mlp_s1001 baat_mlp_lr3e-3 baat_mlp_lr1e-2; do
  EVAL_SEED=2000 bash $R/run_eval.sh $ALOHA_OUT/$d
done
.venv/bin/python scripts/diagnose_closed_loop.py --policy-path $ALOHA_OUT/baat_mlp/train/checkpoints/last/pretrained_model \
  --dataset-root $ALOHA_OUT/data --repo-id local/aloha_transfer_cube --episodes 20 --seed 1000 \
  --variants executed,none,state_first --out $ALOHA_OUT/baat_mlp/diagnose
for r in 8 4; do .venv/bin/python scripts/diagnose_closed_loop.py --policy-path $ALOHA_OUT/baat_mlp/train/checkpoints/last/pretrained_model \
  --dataset-root $ALOHA_OUT/data --repo-id local/aloha_transfer_cube --episodes 20 --seed 1000 --variants executed --replan $r \
  --offline-frames 0 --out $ALOHA_OUT/baat_mlp/diagnose_replan$r; done
