#!/usr/bin/env bash
# BAAT on MetaWorld-state (default), MetaWorld from pixels or ALOHA-state, end to end, in one output folder:
#   record scripted demos -> train the tokenizer -> train the policy -> lerobot-eval on unseen seeds
#   -> replay SR of the tokenizer -> per-task success table (markdown), JSON, PNG, commands, timings.
#
#   scripts/quickstart.sh [--embodiment metaworld|metaworld_pixels|aloha] --preset smoke|cpu|paper [--out DIR]
#
# metaworld smoke: 3 tasks x 3 demos, seconds-long trainings, 2 eval episodes per task (plumbing, < 10 min on 2 cores)
# metaworld cpu:   MT50 x 10 demos, CPU-sized tokenizer and policy, 10 eval episodes per task (the real CPU run)
# metaworld paper: MT50 x 50 demos, the paper's sizes, 50 eval episodes per task (for a GPU)
# metaworld_pixels smoke: reach x 2 demos at 64 px, 1 eval episode on LeRobot's metaworld env (plumbing, ~6 min)
# metaworld_pixels cpu:   5 short tasks x 10 demos at 64 px, conv4 trunk, 5 eval episodes per task (~1 h)
# aloha smoke:     transfer_cube x 3 demos, seconds-long trainings, 2 eval episodes (plumbing)
# aloha cpu:       transfer_cube x 30 demos, configs/tokenizer_aloha_cpu.yaml, policy 2000 steps at batch 64, 20 eval episodes
set -euo pipefail

EMBODIMENT="metaworld"
PRESET=""
OUT=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --embodiment) EMBODIMENT="${2-}"; shift $(( $# > 1 ? 2 : 1 )) ;;
    --embodiment=*) EMBODIMENT="${1#*=}"; shift ;;
    --preset) PRESET="$2"; shift 2 ;;
    --preset=*) PRESET="${1#*=}"; shift ;;
    --out) OUT="$2"; shift 2 ;;
    --out=*) OUT="${1#*=}"; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "quickstart.sh: unknown argument '$1' (expected [--embodiment metaworld|metaworld_pixels|aloha] --preset smoke|cpu|paper [--out DIR])" >&2; exit 2 ;;
  esac
done

RECORD_FLAGS=()
TOKENIZER_FLAGS=()
case "$EMBODIMENT" in
  metaworld)
    case "$PRESET" in
      smoke) TASKS="reach-v3,button-press-v3,drawer-close-v3"; DEMOS=3; EVAL_EPISODES=2; EVAL_BATCH=2; EPISODE_LENGTH=200 ;;
      cpu)   TASKS="mt50"; DEMOS=10; EVAL_EPISODES=10; EVAL_BATCH=10; EPISODE_LENGTH=500 ;;
      paper) TASKS="mt50"; DEMOS=50; EVAL_EPISODES=50; EVAL_BATCH=25; EPISODE_LENGTH=500 ;;
      *) echo "quickstart.sh: --preset must be one of smoke, cpu, paper; got '${PRESET}'" >&2; exit 2 ;;
    esac
    # --eval.recording=true keeps the rollouts as a dataset instead of rendering videos: software GL
    # renders ~6 frames/s here, which would dominate an MT50 evaluation.
    EVAL_NO_VIDEO="--eval.recording=true"
    NAME="$PRESET" ;;
  metaworld_pixels)
    # LeRobot's metaworld env runs every failed episode to 500 steps (it does not read --env.episode_length) and
    # renders each: the evaluation is the budget, so few episodes of short tasks (configs/baat_metaworld_pixels_cpu.yaml).
    case "$PRESET" in
      smoke) TASKS="reach-v3"; DEMOS=2; EVAL_EPISODES=1; EVAL_BATCH=1; EPISODE_LENGTH=500 ;;
      cpu)   TASKS="handle-press-v3,coffee-button-v3,handle-press-side-v3,plate-slide-side-v3,door-unlock-v3"
             # one env at a time: a batch of synchronous envs renders them all until its slowest episode ends
             DEMOS=10; EVAL_EPISODES=5; EVAL_BATCH=1; EPISODE_LENGTH=500
             TOKENIZER_FLAGS=(--steps=2000) ;;  # the MT50 tokenizer preset's 6000 steps are sized for 50 tasks
      *) echo "quickstart.sh: --preset for --embodiment metaworld_pixels must be one of smoke, cpu; got '${PRESET}'" >&2; exit 2 ;;
    esac
    RECORD_FLAGS=(--obs_type=pixels_agent_pos --image_size=64)  # the presets' --policy.image_size
    # LeRobot's default, stated: this env renders every observation, and lerobot-eval's videos of the first 10
    # episodes cannot be skipped (--eval.recording=true fails on the env's 'pixels/top' feature name).
    EVAL_NO_VIDEO="--env.render_mode=rgb_array"
    NAME="pixels_${PRESET}" ;;
  aloha)
    case "$PRESET" in
      smoke) TASKS="transfer_cube"; DEMOS=3; EVAL_EPISODES=2; EVAL_BATCH=2; EPISODE_LENGTH=400 ;;
      # The measured recipe is configs/baat_aloha_cpu.yaml (docs/benchmarks.md).
      cpu)   TASKS="transfer_cube"; DEMOS=30; EVAL_EPISODES=20; EVAL_BATCH=10; EPISODE_LENGTH=400 ;;
      *) echo "quickstart.sh: --preset for --embodiment aloha must be one of smoke, cpu; got '${PRESET}'" >&2; exit 2 ;;
    esac
    EVAL_NO_VIDEO="--env.render_mode=null"  # no camera at all: aloha_state renders only for videos
    NAME="aloha_${PRESET}" ;;
  *) echo "quickstart.sh: --embodiment must be one of metaworld, metaworld_pixels, aloha; got '${EMBODIMENT}'" >&2; exit 2 ;;
esac

HERE="$(cd "$(dirname "$0")/.." && pwd)"
OUT="${OUT:-outputs/quickstart_${NAME}}"
if [[ -e "$OUT" ]]; then
  echo "quickstart.sh: output folder '$OUT' already exists; remove it or pass --out DIR" >&2
  exit 2
fi
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
PY="${PYTHON:-python}"
# The recorder, env type, tokenizer and policy presets of the embodiment (lerobot_baat.benchmark.embodiments; a missing
# preset file is an error here, before anything runs).
EMB=$("$PY" - "$EMBODIMENT" "$HERE/configs" "$PRESET" <<'EOF'
import sys
from lerobot_baat.benchmark.embodiments import get_embodiment
try:
    emb = get_embodiment(sys.argv[1], "--embodiment")
    print(emb.recorder, emb.env_type, emb.tokenizer_config(sys.argv[2], sys.argv[3]), emb.policy_config(sys.argv[2], sys.argv[3]))
except (ValueError, FileNotFoundError) as err:
    sys.exit(f"quickstart.sh: {err}")
EOF
) || exit 2
read -r RECORDER ENV_TYPE TOKENIZER_CONFIG POLICY_CONFIG <<< "${EMB##*$'\n'}"  # its last line
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
REPO_ID="local/${EMBODIMENT}_${PRESET}"
EVAL_SEED=1000  # lerobot-eval's default; the recorder's demo seeds start at 100000 (checked below)

: > "$OUT/commands.txt"
: > "$OUT/timings.txt"
run() {  # run NAME CMD...: log the command, time it, keep its output
  local name="$1"; shift
  printf '%q ' "$@" >> "$OUT/commands.txt"; echo >> "$OUT/commands.txt"
  local t0=$SECONDS
  echo "== [$name] $*"
  "$@" > "$OUT/log_${name}.txt" 2>&1 || { echo "quickstart.sh: step '$name' failed; see $OUT/log_${name}.txt" >&2; tail -n 30 "$OUT/log_${name}.txt" >&2; exit 1; }
  echo "$name $((SECONDS - t0))" >> "$OUT/timings.txt"
  echo "   done in $((SECONDS - t0)) s"
}

run record "$RECORDER" --tasks="$TASKS" --episodes_per_task="$DEMOS" \
  --root="$OUT/data" --repo_id="$REPO_ID" --episode_length="$EPISODE_LENGTH" ${RECORD_FLAGS[@]+"${RECORD_FLAGS[@]}"}

"$PY" - "$OUT/data" "$EVAL_SEED" "$EVAL_EPISODES" <<'EOF'
import sys
from lerobot_baat.benchmark.embodiments import recorded_embodiment
seeds = recorded_embodiment(sys.argv[1]).load_recorded_seeds(sys.argv[1], include_dropped=True)
used = {s for task_seeds in seeds.values() for s in task_seeds}
start, n = int(sys.argv[2]), int(sys.argv[3])
clash = sorted(used & set(range(start, start + n)))
if clash:
    sys.exit(f"quickstart.sh: evaluation seeds {clash} were used by the demonstrations")
EOF

run tokenizer lerobot-baat-train-tokenizer --config_path="$TOKENIZER_CONFIG" \
  --dataset.repo_id="$REPO_ID" --dataset.root="$OUT/data" --output_dir="$OUT/tokenizer" \
  ${TOKENIZER_FLAGS[@]+"${TOKENIZER_FLAGS[@]}"}

run replay "$PY" -m lerobot_baat.benchmark.replay_sr --tokenizer="$OUT/tokenizer/tokenizer" --dataset_root="$OUT/data" \
  --repo_id="$REPO_ID" --max_episodes_per_task=3 --out="$OUT/replay_sr.json"

run policy lerobot-train --config_path="$POLICY_CONFIG" \
  --policy.tokenizer_path="$OUT/tokenizer/tokenizer" --dataset.repo_id="$REPO_ID" --dataset.root="$OUT/data" \
  --output_dir="$OUT/policy" --job_name="baat_${NAME}"

run eval lerobot-eval --policy.path="$OUT/policy/checkpoints/last/pretrained_model" \
  --env.type="$ENV_TYPE" --env.task="$TASKS" --env.episode_length="$EPISODE_LENGTH" \
  --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size="$EVAL_BATCH" --eval.use_async_envs=false \
  "$EVAL_NO_VIDEO" --seed="$EVAL_SEED" --output_dir="$OUT/eval"

"$PY" - "$OUT" "$PRESET" "$TASKS" "$DEMOS" "$EVAL_EPISODES" "$EVAL_SEED" "$EMBODIMENT" <<'EOF'
import json, os, platform, sys
from pathlib import Path
from lerobot_baat.benchmark.embodiments import get_embodiment
from lerobot_baat.benchmark.report import load_eval_info, write_report
out, preset, tasks, demos, n_eval, seed, embodiment = sys.argv[1:]
emb = get_embodiment(embodiment)
times = dict(line.split() for line in Path(out, "timings.txt").read_text().splitlines())
tok = json.loads(Path(out, "tokenizer", "tokenizer", "metrics.json").read_text())
replay = json.loads(Path(out, "replay_sr.json").read_text())
notes = [
    f"preset `{preset}`: tasks `{tasks}`, {demos} {emb.demos} per task",
    f"evaluation: {n_eval} episodes per task, lerobot-eval seeds {seed}..{int(seed) + int(n_eval) - 1} (never used by the demos)",
    "wall time (s): " + ", ".join(f"{k} {v}" for k, v in times.items()),
    f"tokenizer: held-out recon MSE {tok['recon_mse_normalized']:.4f} (normalized); replay SR "
    f"{100 * replay['replay_success_rate']:.0f}% on {replay['n_episodes']} demos (ground-truth replay "
    f"{100 * replay['ground_truth_replay_success_rate']:.0f}%)",
    f"machine: {platform.machine()}, {os.cpu_count()} CPUs",
]
paths = write_report({"baat": load_eval_info(Path(out, "eval"), tasks, emb)}, out, f"BAAT on {emb.label} ({preset})", notes)
print(Path(paths["markdown"]).read_text())
EOF
echo "quickstart.sh: results in $OUT (results.md, results.json, results.png, commands.txt)"
