"""lerobot_baat.benchmark.ceiling and scripts/ceiling_metaworld.py on short real MetaWorld episodes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("metaworld")

from baat_testing import load_script, tiny_tokenizer_config  # noqa: E402

from lerobot_baat.benchmark.ceiling import (  # noqa: E402
    Mode,
    Planner,
    decode_labels,
    expert_chunk,
    forced_prefix_labels,
    parse_modes,
    run_episode,
    run_task,
)
from lerobot_baat.benchmark.envs.metaworld_state import MetaworldStateEnv  # noqa: E402
from lerobot_baat.benchmark.metaworld_experts import make_expert_policy, run_expert_episode  # noqa: E402

# reach-v3 within 50 steps: the expert succeeds from seed 1000 (47 steps) and not from seed 1001 (53).
TASK, LENGTH, SEEDS, H, REPLAN = "reach-v3", 50, (1000, 1001), 8, 3


@pytest.fixture(scope="module")
def env():
    e = MetaworldStateEnv(task=TASK, render_mode=None, episode_length=LENGTH)
    yield e
    e.close()


@pytest.fixture(scope="module")
def expert():
    return make_expert_policy(TASK)


@pytest.fixture(scope="module")
def tiny_policy():
    """A randomly initialized tiny BAAT for MetaWorld's features, unit statistics (policy, pre, post)."""
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors
    from policy_testing import tiny_policy_config

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    torch.manual_seed(0)
    shapes = {"observation.state": (FeatureType.STATE, 4), "observation.environment_state": (FeatureType.ENV, 39)}
    cfg = tiny_policy_config(tokenizer=tiny_tokenizer_config(action_dim=4), n_action_steps=REPLAN,
                             input_features={k: PolicyFeature(type=t, shape=(n,)) for k, (t, n) in shapes.items()},
                             output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))})
    stats = {k: {"mean": np.zeros(n, np.float32), "std": np.ones(n, np.float32)}
             for k, n in (("observation.state", 4), ("observation.environment_state", 39), ("action", 4))}
    stats["action"]["std"] = np.full(4, 0.5, np.float32)
    policy = BAATPolicy(cfg, dataset_stats=stats).eval()
    with torch.no_grad():  # a fresh decoder's output layer is zero: random weights make it read codes and history
        for p in policy.tokenizer.decoder.parameters():
            p.normal_(0.0, 0.3)
    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    return policy, pre, post


def replayed_oracle(env, expert, seed: int, executed: np.ndarray) -> np.ndarray:
    """The oracle chunk after ``executed``, computed without any copy: replay from the seed, then run the
    expert H steps in the env itself."""
    env.reset(seed=seed)
    mw = env.metaworld_env
    for a in executed:
        env.step(a)
    mw.max_path_length = 10**9
    obs, chunk = env.raw_observation, []
    for _ in range(H):
        chunk.append(np.clip(expert.get_action(obs.copy()), -1, 1).astype(np.float32))
        obs = mw.step(chunk[-1])[0]
    return np.stack(chunk)


def test_expert_mode_is_the_expert_itself_action_for_action(env, expert):
    successes = []
    for seed in SEEDS:
        own = run_expert_episode(env, seed, policy=expert)
        got = run_episode(env, Planner(Mode("expert"), expert, H), seed, REPLAN)
        # steps 1, 2 of every chunk come from the copy: a copy that is not the current state changes them, and
        # an env not restored after the copy's rollout shows in the observations
        assert np.array_equal(got["executed"], own.actions) and got["success"] == own.success
        assert np.array_equal(got["observations"], own.environment_state)
        successes.append(own.success)
    assert successes == [True, False]  # both outcomes are covered
    res = run_task(env, Mode("expert"), list(SEEDS), REPLAN, expert, horizon=H)
    assert res["success"] == successes == run_task(env, Mode("direct"), list(SEEDS), REPLAN, expert)["success"]


def test_expert_chunk_leaves_the_env_as_it_was(env, expert):
    env.reset(seed=SEEDS[0])
    for _ in range(5):
        env.step(np.full(4, 0.3, np.float32))
    chunk = expert_chunk(env, expert, H)
    assert np.array_equal(chunk, replayed_oracle(env, expert, SEEDS[0], np.full((5, 4), 0.3, np.float32)))


def test_tokens_mode_decodes_the_oracle_with_the_executed_history(env, expert, tiny_policy):
    policy, pre, post = tiny_policy
    tok = policy.tokenizer
    seed = SEEDS[0]
    chunks = []
    got = run_episode(env, Planner(Mode("tokens"), expert, H, policy, pre), seed, REPLAN, post,
                      on_chunk=lambda step, chunk, history: chunks.append((step, chunk.clone())))
    executed = got["executed"]
    assert len(chunks) == -(-got["steps"] // REPLAN) > 3
    for step, chunk in chunks:
        oracle = torch.from_numpy(replayed_oracle(env, expert, seed, executed[:step]))[None]
        history = None if step == 0 else torch.from_numpy(executed[step - 1])[None]  # the action executed last
        expected = decode_labels(policy, tok.encode(oracle), history)
        assert torch.allclose(chunk, expected, atol=1e-6)
        n = min(REPLAN, got["steps"] - step)
        assert np.allclose(executed[step : step + n], expected[0, :n].numpy(), atol=1e-6)
    # the decoder reads the history: without it the chunks differ (the check above would fail)
    step, chunk = chunks[1]
    oracle = torch.from_numpy(replayed_oracle(env, expert, seed, executed[:step]))[None]
    assert not torch.allclose(chunk, decode_labels(policy, tok.encode(oracle), None), atol=1e-4)


def test_prefix_modes_span_the_policy_and_the_oracle(env, expert, tiny_policy):
    policy, pre, _ = tiny_policy
    num_slots = policy.tokenizer.config.num_slots
    env.reset(seed=SEEDS[0])
    obs = env.step(np.full(4, 0.2, np.float32))[0]
    planner = Planner(Mode("policy"), expert, H, policy, pre)
    batch = planner.batch(env, obs)
    oracle = policy.tokenizer.encode(torch.from_numpy(expert_chunk(env, expert, H))[None])
    own = policy.predict_labels(batch)
    assert not torch.equal(own, oracle)
    assert torch.equal(forced_prefix_labels(policy, batch, oracle, num_slots), oracle)
    assert torch.equal(forced_prefix_labels(policy, batch, oracle, 0), own)
    labels = forced_prefix_labels(policy, batch, oracle, 2)
    assert torch.equal(labels[:, :2], oracle[:, :2])
    # after the forced slots, each slot is the policy's argmax given the slots before it (teacher forced)
    logits = policy.model.ar(policy.model.obs_encoder(**policy._observation(batch)), labels)
    greedy = torch.stack([lg.argmax(-1) for lg in logits], dim=-1)
    assert torch.equal(labels[:, 2:], greedy[:, 2:])
    with pytest.raises(ValueError, match="num_slots"):
        forced_prefix_labels(policy, batch, oracle, num_slots + 1)


def test_prefix_episodes_reproduce_tokens_and_policy_episodes(env, expert, tiny_policy):
    from lerobot.envs.utils import preprocess_observation

    policy, pre, post = tiny_policy
    num_slots = policy.tokenizer.config.num_slots
    seed = SEEDS[0]

    def episode(mode):
        return run_episode(env, Planner(mode, expert, H, policy, pre), seed, REPLAN, post)["executed"]

    assert np.array_equal(episode(Mode("prefix", num_slots)), episode(Mode("tokens")))
    own = episode(Mode("policy"))
    assert np.array_equal(episode(Mode("prefix", 0)), own)
    # the policy mode is select_action's loop (n_action_steps = REPLAN), as lerobot-eval runs it
    policy.reset()
    obs, _ = env.reset(seed=seed)
    for want in own:
        batch = preprocess_observation({k: v[None] for k, v in obs.items()})
        batch["task"] = [env.task_description]
        action = post(policy.select_action(pre(batch)))[0].numpy()
        assert np.array_equal(action, want)
        obs, *_ = env.step(action)


def test_parse_modes_expands_prefix_and_names_bad_input():
    modes = parse_modes("direct,expert,tokens,prefix,prefix_3,policy", "0,16")
    assert [m.name for m in modes] == ["direct", "expert", "tokens", "prefix_0", "prefix_16", "prefix_3", "policy"]
    with pytest.raises(ValueError, match="--modes.*'bogus'"):
        parse_modes("tokens,bogus")
    with pytest.raises(ValueError, match="--prefix-k"):
        parse_modes("prefix", "")
    with pytest.raises(ValueError, match="--prefix-k.*'1,x'"):
        parse_modes("prefix", "1,x")


def test_script_resumes_by_task_and_refuses_other_settings(tmp_path):
    script = load_script("ceiling_metaworld")
    out = tmp_path / "ceiling"
    base = ["--tasks", TASK, "--episodes", "2", "--seed", str(SEEDS[0]), "--episode-length", "30", "--horizon", "4",
            "--replan", "2", "--out", str(out)]
    assert script.main(base + ["--modes", "direct"]) == 0
    first = (out / "episodes" / "direct" / f"{TASK}.json").stat().st_mtime_ns
    assert script.main(base + ["--modes", "direct,expert"]) == 0  # direct is kept, expert added
    assert (out / "episodes" / "direct" / f"{TASK}.json").stat().st_mtime_ns == first
    doc = json.loads((out / "ceiling.json").read_text())
    assert doc["per_task"][TASK]["direct"] == doc["per_task"][TASK]["expert"]
    assert doc["splits"][0]["a"] == "direct" and doc["splits"][0]["difference"] == 0
    assert "| direct |" in (out / "ceiling.md").read_text()
    # A lerobot-eval output of the whole suite numbers its tasks within it: --eval-tasks names the suite.
    from lerobot_baat.benchmark.embodiments import get_embodiment

    (suite, names), = get_embodiment("metaworld").resolve_tasks("mt50", "task")
    info = tmp_path / "eval_info.json"
    info.write_text(json.dumps({"per_task": [{"task_group": suite, "task_id": names.index(TASK),
                                              "metrics": {"successes": doc["per_task"][TASK]["direct"]}}]}))
    assert script.main(base + ["--modes", "direct", "--report-only", "--eval-info", str(info)]) == 2  # mt50/<i> only
    assert script.main(base + ["--modes", "direct", "--report-only", "--eval-info", str(info),
                               "--eval-tasks", "mt50"]) == 0
    assert "| lerobot_eval |" in (out / "ceiling.md").read_text()
    assert script.main([*base[:-4], "--replan", "3", "--out", str(out), "--modes", "direct"]) == 2
    with pytest.raises(SystemExit):
        script.parse_args(["--out", str(out), "--modes", "tokens"])  # tokens needs --policy-path
