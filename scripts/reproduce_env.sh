# shellcheck shell=bash
# Sourced by docs/results/*/reproduce.sh, from the checkout: the venv with the bench extras, one thread per
# process (the measured runs used one), offline, and `record_mt50_demos DIR [FLAG...]`, the MT50 recording every
# MetaWorld row trains on (10 perturbed scripted demos per task, 500 steps), skipped when DIR already holds it.
bash scripts/setup_venv.sh bench
export PATH="$PWD/.venv/bin:$PATH" OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"

record_mt50_demos() {
  local root=$1
  shift
  if [[ ! -f "$root/meta/info.json" ]]; then
    lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=10 --root="$root" \
      --repo_id=local/metaworld_cpu --episode_length=500 "$@"
  fi
}
