"""`lerobot-baat-policy-server` decodes each chunk with the action it sent for the step before it.

Through a real gRPC server (in process, a free port on 127.0.0.1) and LeRobot's own client-side message
types (`RemotePolicyConfig`, `TimedObservation` pickled and streamed with `send_bytes_in_chunks`,
`TimedAction` lists back), on a tiny state-only `baat` checkpoint saved with its processors (the async
server only forwards `observation.state`, cameras and the task). Seconds on the CPU.
"""

from __future__ import annotations

import pickle

import pytest
import torch
from policy_testing import tiny_policy_config

STATE_DIM, ACTION_DIM, N = 4, 4, 6  # N = the client's actions_per_chunk
MOTORS = [f"m{i}.pos" for i in range(STATE_DIM)]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A state-only `baat` policy with action statistics, saved with its pre/post-processors."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    torch.manual_seed(0)
    cfg = tiny_policy_config()
    cfg.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,))}
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}
    g = torch.Generator().manual_seed(1)
    actions = torch.randn(500, ACTION_DIM, generator=g) * torch.tensor([1.0, 2.0, 0.5, 1.0]) + 0.3
    stats = {
        "observation.state": {"mean": torch.zeros(STATE_DIM), "std": torch.ones(STATE_DIM),
                              "min": -torch.ones(STATE_DIM) * 3, "max": torch.ones(STATE_DIM) * 3},
        "action": {"mean": actions.mean(0), "std": actions.std(0), "min": actions.min(0).values,
                   "max": actions.max(0).values, "q01": actions.quantile(0.01, 0), "q99": actions.quantile(0.99, 0)},
    }
    policy = BAATPolicy(cfg, dataset_stats=stats)
    with torch.no_grad():  # untrained output layers start at zero: give every weight a value, as training would
        for p in policy.parameters():
            p.add_(torch.randn(p.shape, generator=g) * 0.2)
    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    out = tmp_path_factory.mktemp("async") / "pretrained_model"
    for obj in (policy, pre, post):
        obj.save_pretrained(out)
    return out


@pytest.fixture(scope="module")
def served(checkpoint, tmp_path_factory):
    """(port, server object) of a running BAATPolicyServer; LeRobot's logger writes logs/ into the cwd."""
    import os
    from concurrent import futures

    import grpc

    cwd = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("server_cwd"))
    try:
        from lerobot.async_inference.configs import PolicyServerConfig
        from lerobot.transport import services_pb2_grpc

        from lerobot_baat.policy.server import BAATPolicyServer, admit_baat

        admit_baat()
        cfg = PolicyServerConfig(host="127.0.0.1", port=1, fps=30, inference_latency=0.0, obs_queue_timeout=5)
        servicer = BAATPolicyServer(cfg)
        server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
        services_pb2_grpc.add_AsyncInferenceServicer_to_server(servicer, server)
        port = server.add_insecure_port("127.0.0.1:0")
        server.start()
    finally:
        os.chdir(cwd)
    yield port, servicer
    server.stop(grace=None)


def robot_features() -> dict:
    """What RobotClient sends as lerobot_features for a robot with 4 motors and no camera."""
    from types import SimpleNamespace

    from lerobot.async_inference.helpers import map_robot_keys_to_lerobot_features

    return map_robot_keys_to_lerobot_features(SimpleNamespace(observation_features={m: float for m in MOTORS}))


class Client:
    """The calls LeRobot's RobotClient makes, with its message types, on its own channel."""

    def __init__(self, port: int, checkpoint, ready: bool = True):
        import grpc
        from lerobot.async_inference.helpers import RemotePolicyConfig
        from lerobot.transport import services_pb2, services_pb2_grpc

        self.pb = services_pb2
        # A local subchannel pool: a second Client is a second connection (a second peer), as a second robot.
        self.channel = grpc.insecure_channel(f"127.0.0.1:{port}", options=[("grpc.use_local_subchannel_pool", 1)])
        self.stub = services_pb2_grpc.AsyncInferenceStub(self.channel)
        self.features = robot_features()
        if ready:
            self.stub.Ready(services_pb2.Empty())
            spec = RemotePolicyConfig("baat", str(checkpoint), self.features, N, "cpu")
            self.stub.SendPolicyInstructions(services_pb2.PolicySetup(data=pickle.dumps(spec)))

    def chunk(self, timestep: int, state: torch.Tensor) -> list:
        """Send the observation of `timestep` (must_go, as the client's empty queue sends it), get the chunk."""
        from lerobot.async_inference.helpers import TimedObservation
        from lerobot.transport.utils import send_bytes_in_chunks

        raw = {m: float(v) for m, v in zip(MOTORS, state)} | {"task": "reach"}
        obs = TimedObservation(timestamp=0.0, timestep=timestep, observation=raw, must_go=True)
        self.stub.SendObservations(send_bytes_in_chunks(pickle.dumps(obs), self.pb.Observation, silent=True))
        reply = self.stub.GetActions(self.pb.Empty())
        assert reply.data, "the server returned no actions"
        timed = pickle.loads(reply.data)
        assert [a.get_timestep() for a in timed] == list(range(timestep, timestep + N))
        return timed

    def close(self):
        self.channel.close()


@pytest.fixture(scope="module")
def local(checkpoint):
    """predict(state, history) -> (N, A): the checkpoint run locally through the server's pipelines."""
    from lerobot.async_inference.helpers import raw_observation_to_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy.from_pretrained(str(checkpoint))
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    features = robot_features()

    def predict(state, history=None):
        raw = {m: float(v) for m, v in zip(MOTORS, state)} | {"task": "reach"}
        obs = pre(raw_observation_to_observation(raw, features, policy.config.image_features))
        h = None if history is None else history.reshape(1, ACTION_DIM)
        chunk = policy.predict_action_chunk(obs, history=h)[:, :N]
        return torch.stack([post(chunk[:, i]) for i in range(N)], dim=1)[0]

    return predict


def actions(timed) -> torch.Tensor:
    return torch.stack([a.get_action() for a in timed])


def states(n: int) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(3)
    return [torch.randn(STATE_DIM, generator=g) * 2 for _ in range(n)]


def test_chunk_for_t_is_decoded_with_the_action_sent_for_t_minus_1(served, checkpoint, local):
    port, _ = served
    s0, s1, s2 = states(3)
    client = Client(port, checkpoint)
    try:
        first = client.chunk(0, s0)  # timesteps 0..5: a client's first observation has no history
        assert torch.allclose(actions(first), local(s0), atol=1e-5)
        sent_for_2 = first[2].get_action()
        second = client.chunk(3, s1)  # timesteps 3..8: history = what was sent for timestep 2
        assert torch.allclose(actions(second), local(s1, history=sent_for_2), atol=1e-5)
        no_history = local(s1)
        assert not torch.allclose(actions(second), no_history, atol=1e-3), "history made no difference"
        assert not torch.allclose(actions(second), local(s1, history=first[3].get_action()), atol=1e-3)
        # Both chunks were sent an action for #4: the later one's (second[1]) is the history of #5.
        third = client.chunk(5, s2)
        assert torch.allclose(actions(third), local(s2, history=second[1].get_action()), atol=1e-5)
        assert not torch.allclose(actions(third), local(s2, history=first[4].get_action()), atol=1e-3)
        # Nothing was sent for timestep 99: no history.
        assert torch.allclose(actions(client.chunk(100, s0)), local(s0), atol=1e-5)
    finally:
        client.close()


def test_history_is_per_client_and_reset_by_ready(served, checkpoint, local):
    port, _ = served
    s0, s1 = states(2)
    a = Client(port, checkpoint)
    try:
        sent_for_0 = a.chunk(0, s0)[0].get_action()
        # A second connection (another peer) that never called Ready: what `a` was sent is not its history.
        b = Client(port, checkpoint, ready=False)
        try:
            assert torch.allclose(actions(b.chunk(1, s1)), local(s1), atol=1e-5)
        finally:
            b.close()
        assert torch.allclose(actions(a.chunk(1, s1)), local(s1, history=sent_for_0), atol=1e-5)
        # `a` calls Ready again on the same connection (as RobotClient.start does): a new session, no history.
        a.stub.Ready(a.pb.Empty())
        assert torch.allclose(actions(a.chunk(1, s1)), local(s1), atol=1e-5)
    finally:
        a.close()
