"""`lerobot-baat-policy-server` as a user starts it: its own process, a loopback port, LeRobot's client calls.

tests/test_async_history.py checks the history rule on a server object inside the test process; this runs the
installed command and checks the same rule across the process boundary: the chunk for timestep t is decoded
with the action the server sent for t-1, compared with the same checkpoint run here. The client is that
test's: LeRobot's RobotClient calls (Ready, SendPolicyInstructions, SendObservations, GetActions) with its
message types. Every wait is bounded: the port by START_TIMEOUT_S, the whole exchange by a watchdog that
kills the server, which fails any call still waiting on it.
"""

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch
from test_async_history import Client, actions, checkpoint, local, states  # noqa: F401  (fixtures too)

SERVER = Path(sys.executable).parent / "lerobot-baat-policy-server"
ENV = {"HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
START_TIMEOUT_S = 90  # imports of torch, LeRobot and grpc on a loaded 2-core machine
WATCHDOG_S = 240  # start plus the exchange: a few chunks of a tiny policy on the CPU
STOP_TIMEOUT_S = 10


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until_listening(proc: subprocess.Popen, port: int, log: Path) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"{SERVER.name} exited with {proc.returncode} before listening:\n"
                        f"{log.read_text()[-4000:]}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.2)
    pytest.fail(f"{SERVER.name} not listening on 127.0.0.1:{port} after {START_TIMEOUT_S} s:\n"
                f"{log.read_text()[-4000:]}")


@pytest.fixture
def server(tmp_path):
    """(port, log file) of a running `lerobot-baat-policy-server`; it writes logs/ into its cwd, tmp_path."""
    assert SERVER.is_file(), f"{SERVER} is not installed (pip install -e '.[async]')"
    port = free_port()
    log = tmp_path / "server.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [str(SERVER), "--host=127.0.0.1", f"--port={port}", "--fps=30", "--inference_latency=0",
             "--obs_queue_timeout=5"],
            cwd=tmp_path, env={**os.environ, **ENV}, stdout=out, stderr=subprocess.STDOUT,
        )
    watchdog = threading.Timer(WATCHDOG_S, proc.kill)
    watchdog.start()
    try:
        wait_until_listening(proc, port, log)
        yield port, log
    finally:
        watchdog.cancel()
        proc.terminate()
        try:
            proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=STOP_TIMEOUT_S)


def test_server_process_decodes_with_the_action_it_sent_before(server, checkpoint, local):  # noqa: F811
    port, log = server
    s0, s1 = states(2)
    client = Client(port, checkpoint)
    try:
        first = client.chunk(0, s0)  # timesteps 0..5: a client's first observation has no history
        assert torch.allclose(actions(first), local(s0), atol=1e-5)
        second = client.chunk(3, s1)  # timesteps 3..8: history = what the server sent for timestep 2
        sent_for_2 = first[2].get_action()
        assert torch.allclose(actions(second), local(s1, history=sent_for_2), atol=1e-5), (
            "the chunk for #3 is not the one decoded with the action sent for #2 as history"
        )
        assert not torch.allclose(actions(second), local(s1), atol=1e-3), "history made no difference"
    finally:
        client.close()
    assert "Observation #3: chunk decoded with history the action sent for #2" in log.read_text()
