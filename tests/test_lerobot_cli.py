"""`baat` through LeRobot's own command-line tools, on MetaWorld demonstrations recorded here.

Covers: plugin discovery without flags, lerobot-baat-train-tokenizer, lerobot-train in both tokenizer
modes with periodic eval, --resume across the stage switch, lerobot-eval, and the async server launcher.
Sizes are tiny; each command runs in seconds to tens of seconds.
"""

import json
import math
import os
import pickle
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
ENV = {"HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
TINY = [
    "--policy.tokenizer.horizon=8", "--policy.tokenizer.num_slots=4", "--policy.tokenizer.dim_model=32",
    "--policy.tokenizer.n_encoder_layers=1", "--policy.tokenizer.n_decoder_layers=1", "--policy.tokenizer.n_heads=2",
    "--policy.tokenizer.dim_feedforward=64", "--policy.tokenizer.num_pairs=8", "--policy.n_action_steps=6",
    "--policy.dim_model=32", "--policy.n_layers=1", "--policy.n_heads=2", "--policy.dim_feedforward=64",
    "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.scheduler_warmup_steps=2",
]
EVAL = [
    "--env.type=metaworld_state", "--env.task=reach-v3", "--env.episode_length=16",
    "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false",
]


NOISE = ("torchcodec", "libav", "FFmpeg", "load_library", "ctypes", "_dlopen", "direct cause", "Could not load")


RUN_TIMEOUT_S = 600


def run(cmd: list[str], cwd: Path) -> str:
    # Its own process group, so that a command past its time is killed with every process it started (torchrun's
    # ranks would otherwise outlive it and hold the cores the rest of the suite runs on).
    proc = subprocess.Popen(cmd, cwd=cwd, env={**os.environ, **ENV},  # read now: conftest sets HF_LEROBOT_HOME
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=RUN_TIMEOUT_S)
        status = f"exit code {proc.returncode}"
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        status = f"still running after {RUN_TIMEOUT_S} s, killed"
    if proc.returncode != 0:
        # LeRobot logs a long torchcodec fallback traceback on machines without FFmpeg: drop it.
        lines = [ln for ln in out.splitlines() if not any(n in ln for n in NOISE)]
        raise AssertionError(f"{' '.join(cmd)}: {status}:\n" + "\n".join(lines[-80:]))
    return out


def saved_train_step(model_dir: Path) -> int:
    """The policy's optimizer-step counter as saved in a checkpoint's weights."""
    from safetensors.torch import load_file

    return int(load_file(str(model_dir / "model.safetensors"))["train_step"])


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def demos(work):
    root = work / "demos"
    run([str(BIN / "lerobot-baat-record-metaworld"), "--tasks=reach-v3", "--episodes_per_task=3",
         f"--root={root}", "--repo_id=local/mw_reach", "--seed=7"], work)
    return "local/mw_reach", root


def train_cmd(demos, out, *extra):
    repo, root = demos
    return [str(BIN / "lerobot-train"), "--policy.type=baat", *TINY, f"--dataset.repo_id={repo}",
            f"--dataset.root={root}", "--batch_size=16", "--num_workers=0", "--log_freq=2",
            f"--output_dir={out}", *extra]


@pytest.fixture(scope="module")
def two_stage(demos, work):
    """A two-stage lerobot-train run with periodic eval: (output dir, log)."""
    out = work / "two_stage"
    log = run(train_cmd(demos, out, "--policy.tokenizer_steps=6", "--steps=12", "--save_freq=4",
                        "--env_eval_freq=12", *EVAL), work)
    return out, log


def test_two_stage_train_with_periodic_eval_then_resume_across_switch(two_stage, work):
    out, log = two_stage
    assert "BAAT tokenizer frozen at step 6" in log
    ckpts = out / "checkpoints"
    assert {"000004", "000008", "000012"} <= {p.name for p in ckpts.iterdir()}
    model = ckpts / "000012" / "pretrained_model"
    assert (model / "tokenizer" / "model.safetensors").is_file()  # standalone tokenizer artifact
    assert json.loads((model / "tokenizer" / "metrics.json").read_text())["frozen"] is True
    # Periodic evaluation ran inside lerobot-train, at step 12, on the env, and logged its aggregate.
    assert "Eval policy at step 12" in log and re.search(r"Suite \S+ aggregated: \{.*'pc_success'", log)
    # The stage counter travels with the weights.
    assert [saved_train_step(ckpts / s / "pretrained_model") for s in ("000004", "000012")] == [4, 12]
    # Resume from the stage-1 checkpoint (step 4): it continues there (first logged step 6, not 2),
    # crosses the switch again at step 6 and ends at step 12.
    (ckpts / "last").unlink()
    (ckpts / "last").symlink_to("000004")
    log = run([str(BIN / "lerobot-train"), f"--config_path={ckpts / 'last' / 'pretrained_model' / 'train_config.json'}",
               "--resume=true"], work)
    assert "BAAT tokenizer frozen at step 6" in log
    logged = [int(s) for s in re.findall(r"step:(\d+) ", log)]
    assert logged and logged[0] == 6 and logged[-1] == 12, logged
    assert saved_train_step(ckpts / "last" / "pretrained_model") == 12
    # lerobot-eval on the final checkpoint.
    eval_out = work / "eval_out"
    log = run([str(BIN / "lerobot-eval"), f"--policy.path={model}", *EVAL, f"--output_dir={eval_out}"], work)
    info = json.loads(next(eval_out.rglob("eval_info.json")).read_text())
    assert "overall" in info or "per_task" in info or "aggregated" in info


def test_pretrained_tokenizer_mode(demos, work):
    repo, root = demos
    tok_out = work / "tok"
    run([str(BIN / "lerobot-baat-train-tokenizer"), f"--dataset.repo_id={repo}", f"--dataset.root={root}",
         f"--output_dir={tok_out}", "--steps=6", "--batch_size=16", "--tokenizer.horizon=8",
         "--tokenizer.num_slots=4", "--tokenizer.dim_model=32", "--tokenizer.n_encoder_layers=1",
         "--tokenizer.n_decoder_layers=1", "--tokenizer.n_heads=2", "--tokenizer.num_pairs=8", "--device=cpu"], work)
    metrics = json.loads((tok_out / "tokenizer" / "metrics.json").read_text())
    assert metrics["recon_mse_normalized"] >= 0
    out = work / "with_tok"
    cmd = train_cmd(demos, out, f"--policy.tokenizer_path={tok_out / 'tokenizer'}", "--steps=4", "--save_freq=4")
    cmd = [c for c in cmd if not c.startswith("--policy.tokenizer.")]  # the saved tokenizer decides these
    log = run(cmd, work)
    assert "stage:2" in log.replace(" ", "") or "ar_loss" in log
    saved = json.loads((out / "checkpoints" / "000004" / "pretrained_model" / "config.json").read_text())
    assert saved["tokenizer"]["horizon"] == 8 and saved["tokenizer_path"].endswith("tokenizer")
    # Two processes (torchrun: on a CPU, `accelerate launch --cpu` starts one): both ranks train on one
    # offline label table (each writes it atomically; one file results), losses are finite, the
    # checkpoint loads and acts.
    acc_out, cache = work / "two_ranks", work / "two_ranks_cache"
    cmd = train_cmd(demos, acc_out, f"--policy.tokenizer_path={tok_out / 'tokenizer'}", "--steps=4", "--save_freq=4",
                    f"--policy.token_cache_dir={cache}")
    cmd = [c for c in cmd if not c.startswith("--policy.tokenizer.")]
    # --standalone: torchrun picks a free port, so two suites on one host never meet at a fixed one.
    log = run([str(BIN / "torchrun"), "--standalone", "--nproc_per_node=2", *cmd], work)
    assert "Effective batch size: 16 x 2 = 32" in log
    losses = [float(x) for x in re.findall(r"step:\d+ .*? loss:(\S+)", log)]
    assert losses and all(math.isfinite(x) for x in losses)
    assert len(list(cache.glob("*.safetensors"))) == 1 and not list(cache.glob("*.tmp"))
    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy.from_pretrained(str(acc_out / "checkpoints" / "000004" / "pretrained_model"))
    assert int(policy.train_step) == 4


def test_async_server_admits_baat(two_stage, work, monkeypatch):
    """The launcher's server accepts and loads a `baat` checkpoint, and its pipelines yield a chunk."""
    from lerobot_baat.policy.server import admit_baat

    monkeypatch.chdir(work)  # LeRobot's server writes logs/ into the working directory

    assert "baat" in admit_baat()
    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.helpers import RemotePolicyConfig
    from lerobot.async_inference.policy_server import PolicyServer

    model = two_stage[0] / "checkpoints" / "000012" / "pretrained_model"
    server = PolicyServer(PolicyServerConfig(host="127.0.0.1", port=18123))
    spec = RemotePolicyConfig(policy_type="baat", pretrained_name_or_path=str(model), lerobot_features={},
                              actions_per_chunk=6, device="cpu")

    class Ctx:
        def peer(self):
            return "test"

    if hasattr(server, "shutdown_event"):
        server.shutdown_event.clear()
    server.SendPolicyInstructions(type("Req", (), {"data": pickle.dumps(spec)})(), Ctx())
    assert server.policy is not None and server.policy.name == "baat"
    import torch

    batch = server.preprocessor({
        "observation.state": torch.zeros(4), "observation.environment_state": torch.zeros(39), "task": "reach",
    })
    chunk = server.policy.predict_action_chunk(batch)  # what the server calls, without select_action
    assert chunk.shape == (1, 8, 4)
    assert server.postprocessor(chunk[:, 0]).shape == (1, 4)  # the server post-processes per action
