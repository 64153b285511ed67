"""The closed-loop ceiling of a tokenizer on MetaWorld-state: what a perfect token predictor would reach.

At every replanning the scripted expert's next H actions are taken from the current simulator state (the
oracle chunk, `expert_chunk`): MetaWorld's experts are closed-loop controllers of the 39-D observation, so a
chunk is one open-loop rollout of the expert in a copy of the episode's simulator, which is then put back
exactly as it was. The episode loop (`run_episode`) then executes the first ``replan`` actions of the chunk
a mode plans, as `BAATPolicy.select_action` would with ``n_action_steps = replan``, each through the
policy's post-processor as lerobot-eval applies it, the action executed last being the next chunk's
decoder history (none at an episode's first chunk). Modes (`parse_modes`):

* ``direct``: the expert run as a controller (`run_expert_episode`), no chunks: the expert's own success;
* ``expert``: the oracle chunk itself. With an exact copy this is the ``direct`` episode action for action,
  whatever ``replan`` is: the check of the copy;
* ``tokens``: the oracle chunk encoded by the checkpoint's tokenizer and decoded with the executed history,
  as `predict_action_chunk` decodes the policy's labels: the success of a perfect token predictor;
* ``prefix_<k>``: the first k of the L slots are the oracle's labels and the rest the policy's greedy AR
  given them (`ForcedPrefix`, the AR's ``constraint`` hook); ``prefix_L`` is ``tokens``, ``prefix_0`` is
  the policy's greedy labels;
* ``policy``: the checkpoint's own `predict_action_chunk` with the executed history, the reference on the
  same episodes.

The copy (`SimSnapshot`): MuJoCo's integration state (``mjSTATE_INTEGRATION``: time, qpos, qvel, act,
warm start, ctrl, applied forces, mocap poses, equality flags; `mujoco.mj_getState`), the MetaWorld env's
own attributes (its target positions, step counter, previous frame of the observation, everything the
expert and the success check read), and the model's site positions, which MetaWorld's `step` rewrites.
The oracle rolls the episode's own env forward and restores it, which costs a snapshot (~0.7 ms) and a
restore (~0.4 ms) next to the H expert steps. ``copy.deepcopy`` of a MetaWorld env is not a copy: the env is
an ``EzPickle``, so it is rebuilt from its constructor arguments, freshly reset (and it costs ~23 ms).
"""

from __future__ import annotations

import copy
import re
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

# Attributes of a MetaWorld env that a step never changes and that are costly to copy (spaces hold their
# own generators) or must not be copied (the simulator itself, its renderer).
_NOT_SNAPSHOT = frozenset({
    "model", "data", "mujoco_renderer", "observation_space", "action_space", "sawyer_observation_space",
    "_random_reset_space", "goal_space", "hand_space", "discrete_goal_space", "_ezpickle_args", "_ezpickle_kwargs",
})
# metaworld.policies.move warns whenever a gain saturates (every few steps).
_EXPERT_WARNING = "Constant\\(s\\) may be too high"
MODE_KINDS = ("direct", "expert", "tokens", "prefix", "policy")
_NEEDS_ORACLE = ("expert", "tokens", "prefix")


# Simulator copy and the oracle chunk
# ---------------------------------------------------------------------------------------------

@dataclass
class SimSnapshot:
    """Everything a MetaWorld step reads: MuJoCo's integration state, the env's attributes, the sites."""

    state: np.ndarray
    attributes: dict
    site_pos: np.ndarray

    @classmethod
    def take(cls, mw_env) -> SimSnapshot:
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(mw_env.model, spec))
        mujoco.mj_getState(mw_env.model, mw_env.data, state, spec)
        attributes = copy.deepcopy({k: v for k, v in vars(mw_env).items() if k not in _NOT_SNAPSHOT})
        return cls(state, attributes, mw_env.model.site_pos.copy())

    def restore(self, mw_env) -> None:
        """Put ``mw_env`` back; ``mj_forward`` recomputes the derived quantities, as MetaWorld's step ends."""
        import mujoco

        mujoco.mj_setState(mw_env.model, mw_env.data, self.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        vars(mw_env).update(copy.deepcopy(self.attributes))
        mw_env.model.site_pos[:] = self.site_pos
        mujoco.mj_forward(mw_env.model, mw_env.data)


def expert_action(expert, raw_obs: np.ndarray) -> np.ndarray:
    """The expert's action for a 39-D observation, clipped and cast as the recorder executes it. The expert
    gets a copy: the door experts shift the handle's x in the array they are given."""
    return np.clip(expert.get_action(raw_obs.copy()), -1.0, 1.0).astype(np.float32)


def expert_chunk(env, expert, horizon: int) -> np.ndarray:
    """The expert's next ``horizon`` actions (H, 4) float32 from ``env``'s current state (a
    `MetaworldStateEnv` after reset), rolled in the env itself and undone: ``env`` is left exactly as it was.
    The rollout runs past the episode's step limit when it must (a chunk is always H long)."""
    mw = env.metaworld_env
    snapshot = SimSnapshot.take(mw)
    mw.max_path_length = np.iinfo(np.int64).max  # restored with the attributes
    chunk, obs = [], env.raw_observation
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_EXPERT_WARNING)
            for _ in range(horizon):
                chunk.append(expert_action(expert, obs))
                obs = mw.step(chunk[-1])[0]
    finally:
        snapshot.restore(mw)
    return np.stack(chunk)


# Modes
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Mode:
    """One row of the ceiling: ``kind`` in MODE_KINDS, ``k`` the oracle's slots of a ``prefix`` mode."""

    kind: str
    k: int | None = None

    @property
    def name(self) -> str:
        return f"prefix_{self.k}" if self.kind == "prefix" else self.kind

    @property
    def needs_policy(self) -> bool:
        return self.kind in ("tokens", "prefix", "policy")

    @property
    def needs_oracle(self) -> bool:
        return self.kind in _NEEDS_ORACLE


def parse_modes(text: str, prefix_k: str = "", flag: str = "--modes") -> list[Mode]:
    """``"direct,expert,tokens,prefix,policy"`` -> modes; ``prefix`` expands to one mode per k of the comma
    list ``prefix_k``, ``prefix_<k>`` names one. A ValueError names the flag, the expected and the value."""
    try:
        ks = [int(k) for k in str(prefix_k).split(",") if k.strip()]
    except ValueError:
        raise ValueError(f"--prefix-k: expected a comma list of slot counts (integers), got {prefix_k!r}") from None
    modes: list[Mode] = []
    for token in (t.strip() for t in str(text).split(",") if t.strip()):
        match = re.fullmatch(r"prefix_(\d+)", token)
        if match:
            modes.append(Mode("prefix", int(match.group(1))))
        elif token == "prefix":
            if not ks:
                raise ValueError(f"{flag}: 'prefix' needs --prefix-k (a comma list of slot counts), got {prefix_k!r}")
            modes += [Mode("prefix", k) for k in ks]
        elif token in MODE_KINDS:
            modes.append(Mode(token))
        else:
            raise ValueError(f"{flag}: expected a comma list of {list(MODE_KINDS)} or prefix_<k>, got {token!r} in {text!r}")
    if not modes:
        raise ValueError(f"{flag}: expected at least one mode, got {text!r}")
    return list(dict.fromkeys(modes))


class ForcedPrefix:
    """A `decoding_constraint` for `FactorizedARTransformer.generate`: slots < k may take only the given
    labels (B, L, M); later slots are left to ``inner`` (the tokenizer's own constraint, or none), so that
    greedy decoding picks the policy's most likely labels given the forced prefix."""

    def __init__(self, labels: Tensor, k: int, levels: tuple[int, ...], inner=None):
        self.labels, self.k, self.levels, self.inner = labels, int(k), tuple(levels), inner
        self.pad_label = getattr(inner, "pad_label", 0)

    def allowed(self, slot: int) -> list[Tensor] | None:
        if slot < self.k:
            return [torch.nn.functional.one_hot(self.labels[:, slot, m], k).bool() for m, k in enumerate(self.levels)]
        return self.inner.allowed(slot) if self.inner is not None else None

    def update(self, labels: Tensor) -> None:
        if self.inner is not None:
            self.inner.update(labels)

    @property
    def done(self) -> bool:
        return bool(self.inner.done) if self.inner is not None else False


@torch.no_grad()
def forced_prefix_labels(policy, batch: dict, oracle_labels: Tensor, k: int) -> Tensor:
    """The policy's greedy labels (B, L, M) with the first k slots the oracle's (k = 0: its own greedy ones)."""
    tok = policy.tokenizer
    num_slots = tok.config.num_slots
    if not 0 <= k <= num_slots:
        raise ValueError(f"prefix k: expected 0 <= k <= num_slots={num_slots}, got k={k}")
    inner = tok.decoding_constraint(oracle_labels.shape[0], oracle_labels.device, policy.config.constrained_decoding)
    constraint = ForcedPrefix(oracle_labels.to(policy.train_step.device), k, tok.config.fsq_levels, inner)
    return policy.model.generate(0.0, None, None, constraint, **policy._observation(batch))


def decode_labels(policy, labels: Tensor, history: Tensor | None) -> Tensor:
    """Labels (1, L, M) -> raw chunk (1, H, A), decoded as `predict_action_chunk` decodes (no RTC)."""
    tok = policy.tokenizer
    return tok.decode_coords(tok.labels_to_coords(labels), history=history,
                             num_steps=policy.config.decoder_inference_steps)


# The episode loop
# ---------------------------------------------------------------------------------------------

@dataclass
class Planner:
    """Plans the chunks of one mode: `chunk(env, obs, history)` -> (1, H, A) in the policy's action units."""

    mode: Mode
    expert: object
    horizon: int
    policy: object = None
    pre: Callable | None = None
    slot_agreement: list = field(default_factory=list)  # prefix modes: per chunk, (L,) bool, labels == oracle

    def batch(self, env, obs: dict) -> dict:
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation({k: v[None] for k, v in obs.items()})
        batch["task"] = [env.task_description]
        return self.pre(batch)

    @torch.no_grad()
    def chunk(self, env, obs: dict, history: Tensor | None) -> Tensor:
        kind = self.mode.kind
        if kind == "policy":
            return self.policy.predict_action_chunk(self.batch(env, obs), history=history)
        oracle = torch.from_numpy(expert_chunk(env, self.expert, self.horizon))[None]  # (1, H, A)
        if kind == "expert":
            return oracle
        labels = self.policy.tokenizer.encode(oracle.to(self.policy.train_step.device))  # (1, L, M)
        if kind == "prefix":
            predicted = forced_prefix_labels(self.policy, self.batch(env, obs), labels, self.mode.k)
            self.slot_agreement.append((predicted == labels).all(-1)[0].cpu().numpy())
            labels = predicted
        return decode_labels(self.policy, labels, history)


@torch.no_grad()
def run_episode(env, planner: Planner, seed: int, replan: int, post: Callable | None = None,
                on_chunk: Callable | None = None) -> dict:
    """One episode of ``planner``'s mode from ``env.reset(seed=seed)``; ``on_chunk(step, chunk, history)``
    at every new chunk. The history is the action executed last, as `select_action` keeps it (before the
    post-processor), None for the first chunk. Returns ``{"seed", "success", "steps", "executed" (T, A),
    "observations" (T, 39)}``, the environment state seen before each executed action."""
    obs, _ = env.reset(seed=int(seed))
    queue: list[Tensor] = []
    history: Tensor | None = None
    executed, observations, steps, success = [], [], 0, False
    while True:
        if not queue:
            chunk = planner.chunk(env, obs, history)  # (1, H, A)
            if on_chunk is not None:
                on_chunk(steps, chunk, history)
            queue = list(chunk[0, :replan])
        action = queue.pop(0)
        history = action[None].clone()
        sent = (post(history) if post is not None else history)[0].cpu().numpy()
        executed.append(sent)
        observations.append(obs["environment_state"])
        obs, _, terminated, truncated, info = env.step(sent)
        steps += 1
        if terminated or truncated:
            success = bool(info["is_success"])
            break
    return {"seed": int(seed), "success": success, "steps": steps, "executed": np.stack(executed),
            "observations": np.stack(observations)}


def run_task(env, mode: Mode, seeds: list[int], replan: int, expert, policy=None, pre=None, post=None,
             horizon: int | None = None) -> dict:
    """Every seed of one task in one mode -> ``{"success": [bool], "steps": [int], "wall_s", "ms_per_step"}``
    (and ``"slot_agreement"`` (L floats) for a prefix mode). The chunk length is the policy's tokenizer's H,
    else ``horizon`` (the ``expert`` mode runs without a policy)."""
    from lerobot_baat.benchmark.metaworld_experts import run_expert_episode

    if mode.needs_policy and policy is None:
        raise ValueError(f"mode {mode.name!r} needs a BAAT checkpoint (--policy-path), got none")
    horizon = policy.config.tokenizer.horizon if policy is not None else horizon
    if mode.kind != "direct" and not (horizon or 0) >= replan >= 1:
        raise ValueError(f"replan: expected 1 <= replan <= horizon={horizon}, got replan={replan}")
    planner = Planner(mode, expert, horizon, policy, pre)
    t0 = time.perf_counter()
    success, steps = [], []
    for seed in seeds:
        if mode.kind == "direct":
            ep = run_expert_episode(env, seed, policy=expert)
            success.append(ep.success)
            steps.append(ep.length)
        else:
            ep = run_episode(env, planner, seed, replan, post)
            success.append(ep["success"])
            steps.append(ep["steps"])
    wall = time.perf_counter() - t0
    out = {"success": success, "steps": steps, "wall_s": round(wall, 2), "ms_per_step": round(1e3 * wall / sum(steps), 2)}
    if planner.slot_agreement:
        out["slot_agreement"] = np.mean(planner.slot_agreement, axis=0).round(4).tolist()
    return out
