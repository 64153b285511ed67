"""`lerobot-baat-policy-server`: LeRobot's async inference server, admitting `baat` and keeping its history.

LeRobot 0.6.1's `async_inference/policy_server.py` checks the requested policy type against a
hard-coded list (`async_inference.constants.SUPPORTED_POLICIES`) and never imports third-party plugins,
so it rejects `baat`. This launcher imports the plugin, appends `baat` to that list (the server module
holds a reference to the same list object) and serves `BAATPolicyServer`, LeRobot's `PolicyServer` with
one change, with LeRobot's own CLI flags:

    lerobot-baat-policy-server --host=127.0.0.1 --port=8080 --fps=30

The robot side is LeRobot's own, unchanged `python -m lerobot.async_inference.robot_client
--policy_type=baat ...` (it registers plugins itself).

The change: LeRobot's server calls `predict_action_chunk(obs)` with no kwargs, so BAAT would decode every
chunk as an episode's first. `BAATPolicyServer` remembers, per client (the gRPC peer that calls
`GetActions`), the actions it sent by their `TimedAction` timestep, and decodes the chunk for the
observation of timestep t (whose actions it tags t, t+1, ...) with the action it sent for t-1 as
`history`. No history: the client's first observation (timestep 0), after a client's `Ready` (a new or
reconnected client; LeRobot's `Ready` flushes the whole server, and so does this), or when it sent no
action for t-1 (the robot ran past the last chunk). A later chunk's action for a timestep replaces an
earlier one's. The history is the policy's own output for that timestep, before the post-processor: raw
actions, the units `predict_action_chunk(history=...)` takes. A `baat` post-processor leaves actions
unchanged (ACTION is IDENTITY in its normalization; only observations are normalized and the tokenizer
owns action normalization), so it is also exactly what the client received. The server only knows what it
sent: when the client's `aggregate_fn_name` blends overlapping chunks (`weighted_average`, `average`), the
robot executed a blend, not the history used here (docs/deployment.md).

Other policy types served by it run exactly as in LeRobot's server.
"""

from __future__ import annotations

import logging
import threading
from concurrent import futures
from dataclasses import asdict
from pprint import pformat
from typing import Any

import draccus

try:
    import grpc
    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.policy_server import PolicyServer
    from lerobot.transport import services_pb2_grpc  # type: ignore
except ImportError as e:  # grpcio is LeRobot's `async` extra
    raise ImportError(
        f"lerobot-baat-policy-server needs LeRobot's async extra: pip install 'lerobot_policy_baat[async]' ({e})"
    ) from e

POLICY_TYPE = "baat"


def admit_baat() -> list[str]:
    """Register the plugin and add `baat` to the server's supported policy types; returns the list."""
    from lerobot.async_inference import constants

    import lerobot_policy_baat  # noqa: F401  (registers the policy type and processor steps)

    if POLICY_TYPE not in constants.SUPPORTED_POLICIES:
        constants.SUPPORTED_POLICIES.append(POLICY_TYPE)
    return constants.SUPPORTED_POLICIES


class BAATPolicyServer(PolicyServer):
    """LeRobot's `PolicyServer`; a `baat` chunk for timestep t is decoded with the action sent for t-1."""

    def __init__(self, config):
        super().__init__(config)
        self._sent_lock = threading.Lock()
        self._sent: dict[Any, dict[int, Any]] = {}  # client -> {timestep: (B, A) raw action sent}
        self._call = threading.local()  # the client and history of the GetActions call on this thread

    # ---------------------------------------------------------------- per-client memory of what was sent
    def sent_action(self, client, timestep: int):
        """The (B, A) action sent to `client` for `timestep` (the latest chunk's), or None."""
        with self._sent_lock:
            return self._sent.get(client, {}).get(timestep)

    def _remember(self, client, first_timestep: int, chunk) -> None:
        """Store chunk (B, n, A) as the actions for first_timestep.., dropping timesteps < its first - 1."""
        with self._sent_lock:
            sent = self._sent.setdefault(client, {})
            for i in range(chunk.shape[1]):
                sent[first_timestep + i] = chunk[:, i].detach().clone()
            for t in [t for t in sent if t < first_timestep - 1]:
                del sent[t]

    def _forget_all(self) -> None:
        with self._sent_lock:
            self._sent.clear()

    # ---------------------------------------------------------------- LeRobot's hooks
    def Ready(self, request, context):  # noqa: N802
        out = super().Ready(request, context)  # flushes the observation queue and predicted timesteps
        self._forget_all()
        return out

    def GetActions(self, request, context):  # noqa: N802
        self._call.client = context.peer()
        try:
            return super().GetActions(request, context)
        finally:
            self._call.client = None

    def _predict_action_chunk(self, observation_t):
        if self.policy is None or self.policy.name != POLICY_TYPE:
            return super()._predict_action_chunk(observation_t)
        client = getattr(self._call, "client", None)
        t = observation_t.get_timestep()
        self._call.history = self.sent_action(client, t - 1)
        self._call.chunk = None
        try:
            timed_actions = super()._predict_action_chunk(observation_t)  # LeRobot's pre/post-processing
            used = f"the action sent for #{t - 1}" if self._call.history is not None else "absent"
            self.logger.info(f"Observation #{t}: chunk decoded with history {used}")
            self._remember(client, t, self._call.chunk)
        finally:
            self._call.history = self._call.chunk = None
        return timed_actions

    def _get_action_chunk(self, observation):
        if self.policy.name != POLICY_TYPE:
            return super()._get_action_chunk(observation)
        chunk = self.policy.predict_action_chunk(observation, history=getattr(self._call, "history", None))
        chunk = chunk[:, : self.actions_per_chunk, :]  # (B, n, A), raw: what the history takes
        self._call.chunk = chunk
        return chunk


def serve(cfg: PolicyServerConfig) -> None:
    """LeRobot's `serve` (the same `PolicyServerConfig` flags), serving `BAATPolicyServer`."""
    logging.info(pformat(asdict(cfg)))
    policy_server = BAATPolicyServer(cfg)
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    services_pb2_grpc.add_AsyncInferenceServicer_to_server(policy_server, server)
    server.add_insecure_port(f"{cfg.host}:{cfg.port}")
    policy_server.logger.info(f"PolicyServer started on {cfg.host}:{cfg.port}")
    server.start()
    server.wait_for_termination()
    policy_server.logger.info("Server terminated")


def main() -> None:
    admit_baat()
    # Not `@draccus.wrap()` on `serve`: it takes the config class from the annotation, a string under
    # `from __future__ import annotations`, and fails before parsing anything.
    serve(draccus.parse(config_class=PolicyServerConfig))


if __name__ == "__main__":
    main()
