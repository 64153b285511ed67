"""The embodiments this package records, evaluates and compares on, in one table: MetaWorld-state
(``lerobot-baat-record-metaworld``, ``--env.type=metaworld_state``), MetaWorld-pixels (the same recorder with
``--obs_type=pixels_agent_pos``, evaluated on LeRobot's own ``--env.type=metaworld``) and ALOHA-state
(``lerobot-baat-record-aloha``, ``--env.type=aloha_state``).

Our recorders write ``meta/baat_record_seeds.json`` with the recorder's name; ``recorded_embodiment(root)``
reads it, and the dataset's own features (``meta/info.json``: a camera feature or none, `camera_features`) tell
MetaWorld's pixel recordings from its state ones, so a dataset decides its env, its task names, its seeds loader
and its tokenizer preset files
(used by ``replay_sr``, ``metaworld_report``, ``scripts/compare_metaworld.py`` and ``scripts/quickstart.sh``).
Nothing heavy is imported here: the env and recorder modules load when a method asks for them.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

SEEDS_FILE = "meta/baat_record_seeds.json"  # written by both recorders
INFO_FILE = "meta/info.json"  # LeRobotDataset's own metadata: the features


def _metaworld_tasks(spec: str, field_name: str) -> list[tuple[str, list[str]]]:
    from lerobot_baat.benchmark.envs.metaworld_state import resolve_tasks

    return resolve_tasks(spec, field_name)


def _lerobot_metaworld_tasks(spec: str, field_name: str) -> list[tuple[str, list[str]]]:
    """Our task specs (names, mt10, mt50, LeRobot's difficulty groups) as LeRobot's ``metaworld`` env groups them
    when `Embodiment.env_task` passes the names: every task its own group (``create_metaworld_envs``)."""
    return [(t, [t]) for _, tasks in _metaworld_tasks(spec, field_name) for t in tasks]


def _aloha_tasks(spec: str, field_name: str) -> list[tuple[str, list[str]]]:
    """One task: ``aloha_state`` evaluates one task per lerobot-eval run (its eval_info group is the task)."""
    from lerobot_baat.benchmark.envs.aloha_state import TASKS, normalize_task_name

    tokens = [t.strip() for t in str(spec).split(",") if t.strip()]
    try:
        if len(tokens) != 1:
            raise ValueError
        task = normalize_task_name(tokens[0])
    except ValueError:
        raise ValueError(
            f"{field_name}: expected one ALOHA task of {list(TASKS)} (aloha_state evaluates one task per run), "
            f"got {spec!r}"
        ) from None
    return [(task, [task])]


@dataclass(frozen=True)
class Embodiment:
    name: str  # what --embodiment takes
    label: str  # how reports name it
    demos: str  # what its recorder records, for reports
    recorder: str  # the console script that records its datasets (the seeds file's "recorder")
    recorder_module: str  # has load_recorded_seeds(root, include_dropped)
    env_type: str  # lerobot-eval --env.type
    env_module: str  # has the gym env class `env_class_name`
    env_class_name: str
    replay_module: str  # has replay_success(task, seed, actions, env): replay from the seeded initial state
    default_tasks: str
    episode_length: int  # the env's default step limit
    tokenizer_preset: str  # file name in configs/ of a BAAT tokenizer preset; {preset} = smoke, cpu, ...
    policy_preset: str  # file name in configs/ of the BAAT policy (lerobot-train) preset; {preset} as above
    parse_tasks: Callable[[str, str], list[tuple[str, list[str]]]]  # (spec, field name) -> [(group, [task])]
    # Tokenizer presets of the other trained kinds (kind -> file name pattern, as tokenizer_preset).
    type_tokenizer_presets: tuple[tuple[str, str], ...] = ()
    # Its datasets hold camera frames (`camera_features`): the policies see pixels and the agent's state.
    pixels: bool = False
    # Whether its env reads --env.episode_length (LeRobot's metaworld env always runs `episode_length` steps).
    settable_episode_length: bool = True
    # Whether --env.task takes our group names (mt10, mt50) as they are, or only the task names (`env_task`).
    env_reads_groups: bool = True

    @property
    def title(self) -> str:
        return f"{self.label}-{'pixels' if self.pixels else 'state'}"

    def env_task(self, spec: str, field_name: str = "tasks") -> str:
        """The ``--env.task`` value that evaluates the tasks of ``spec``."""
        return spec if self.env_reads_groups else ",".join(self.task_list(spec, field_name))

    def resolve_tasks(self, spec: str, field_name: str = "tasks") -> list[tuple[str, list[str]]]:
        """``[(task_group, [task, ...])]`` in lerobot-eval's order (eval_info.json's task_group / task_id)."""
        return self.parse_tasks(spec, field_name)

    def task_list(self, spec: str, field_name: str = "tasks") -> list[str]:
        """Flat, de-duplicated task names of ``spec``; a ValueError naming ``field_name`` if invalid."""
        return list(dict.fromkeys(t for _, tasks in self.resolve_tasks(spec, field_name) for t in tasks))

    def env_class(self) -> type:
        return getattr(importlib.import_module(self.env_module), self.env_class_name)

    @property
    def replay_success(self) -> Callable:
        return importlib.import_module(self.replay_module).replay_success

    def load_recorded_seeds(self, root: str | Path, include_dropped: bool = False) -> dict[str, list[int]]:
        return importlib.import_module(self.recorder_module).load_recorded_seeds(root, include_dropped=include_dropped)

    def tokenizer_config(self, configs_dir: str | Path, preset: str, kind: str = "baat") -> Path:
        """The tokenizer preset file of ``kind`` for ``preset``; FileNotFoundError naming it when it is missing."""
        if kind == "baat":
            return self._preset_file(self.tokenizer_preset, "tokenizer", configs_dir, preset)
        patterns = dict(self.type_tokenizer_presets)
        if kind not in patterns:
            raise FileNotFoundError(f"--preset: no {kind} tokenizer preset for the {self.name} embodiment")
        return self._preset_file(patterns[kind], f"{kind} tokenizer", configs_dir, preset)

    def policy_config(self, configs_dir: str | Path, preset: str) -> Path:
        """The BAAT policy preset file for ``preset``; FileNotFoundError naming it when it is missing."""
        return self._preset_file(self.policy_preset, "policy", configs_dir, preset)

    def _preset_file(self, pattern: str, what: str, configs_dir: str | Path, preset: str) -> Path:
        path = Path(configs_dir) / pattern.format(preset=preset)
        if not path.is_file():
            known = sorted(p.name for p in Path(configs_dir).glob(pattern.format(preset="*")))
            raise FileNotFoundError(
                f"--preset: no BAAT {what} preset {path.name} for the {self.name} embodiment in {configs_dir} "
                f"(there: {known})"
            )
        return path


METAWORLD = Embodiment(
    name="metaworld", label="MetaWorld", demos="perturbed scripted demos", recorder="lerobot-baat-record-metaworld",
    recorder_module="lerobot_baat.benchmark.record_metaworld", env_type="metaworld_state",
    env_module="lerobot_baat.benchmark.envs.metaworld_state", env_class_name="MetaworldStateEnv",
    replay_module="lerobot_baat.benchmark.metaworld_experts", default_tasks="mt50",
    episode_length=500, tokenizer_preset="tokenizer_{preset}.yaml", policy_preset="baat_metaworld_{preset}.yaml",
    parse_tasks=_metaworld_tasks, type_tokenizer_presets=(("oat", "tokenizer_oat_{preset}.yaml"),),
)
ALOHA = Embodiment(
    name="aloha", label="ALOHA", demos="IK-scripted, replay-verified demos", recorder="lerobot-baat-record-aloha",
    recorder_module="lerobot_baat.benchmark.record_aloha", env_type="aloha_state",
    env_module="lerobot_baat.benchmark.envs.aloha_state", env_class_name="AlohaStateEnv",
    replay_module="lerobot_baat.benchmark.envs.aloha_state", default_tasks="transfer_cube",
    episode_length=400, tokenizer_preset="tokenizer_aloha_{preset}.yaml", policy_preset="baat_aloha_{preset}.yaml",
    parse_tasks=_aloha_tasks,
)
# The same recorder with --obs_type=pixels_agent_pos: LeRobot's own env, the observations it gives (the corner2
# frame and the 4-D agent_pos), and its 500-step episodes, which --env.episode_length does not change (0.6.1).
METAWORLD_PIXELS = dataclasses.replace(
    METAWORLD, name="metaworld_pixels", demos="perturbed scripted demos, camera frames", env_type="metaworld",
    policy_preset="baat_metaworld_pixels_{preset}.yaml", parse_tasks=_lerobot_metaworld_tasks, pixels=True,
    settable_episode_length=False, env_reads_groups=False,
)
EMBODIMENTS = {e.name: e for e in (METAWORLD, METAWORLD_PIXELS, ALOHA)}


def get_embodiment(name: str, field_name: str = "embodiment") -> Embodiment:
    if name not in EMBODIMENTS:
        raise ValueError(f"{field_name}: expected one of {list(EMBODIMENTS)}, got {name!r}")
    return EMBODIMENTS[name]


def read_seeds_file(root: str | Path, field_name: str = "dataset_root") -> dict:
    """The recorder's ``meta/baat_record_seeds.json`` of the dataset at ``root``."""
    path = Path(root) / SEEDS_FILE
    if not path.is_file():
        raise FileNotFoundError(
            f"{field_name}: expected a dataset written by {' or '.join(e.recorder for e in EMBODIMENTS.values())} "
            f"with {path}"
        )
    return json.loads(path.read_text())


def recorded_embodiment(root: str | Path, field_name: str = "dataset_root") -> Embodiment:
    """The embodiment whose recorder wrote the dataset at ``root``."""
    return embodiment_of_seeds(read_seeds_file(root, field_name), root)


def camera_features(root: str | Path) -> dict[str, tuple[int, ...]]:
    """The camera features of the dataset at ``root`` (``meta/info.json``, dtype image or video): key -> (H, W, C)."""
    path = Path(root) / INFO_FILE
    if not path.is_file():
        raise FileNotFoundError(f"dataset_root: expected a LeRobotDataset with {path}")
    features = json.loads(path.read_text())["features"]
    return {k: tuple(f["shape"]) for k, f in features.items() if f.get("dtype") in ("image", "video")}


def embodiment_of_seeds(seeds: dict, root: str | Path) -> Embodiment:
    """The embodiment whose recorder wrote ``seeds`` (the seeds file of the dataset at ``root``), with or without
    cameras as the dataset's features say (`camera_features`)."""
    # The first MetaWorld seeds files had no recorder name.
    recorder = seeds.get("recorder", METAWORLD.recorder)
    pixels = bool(camera_features(root))
    for emb in EMBODIMENTS.values():
        if emb.recorder == recorder and emb.pixels == pixels:
            return emb
    known = [(e.recorder, "pixels" if e.pixels else "state") for e in EMBODIMENTS.values()]
    raise ValueError(
        f"{Path(root) / SEEDS_FILE}: recorder and observations expected one of {known}, got "
        f"({recorder!r}, {'pixels' if pixels else 'state'!r})"
    )


def image_size(root: str | Path) -> int:
    """The side of the square camera frames of a pixel dataset (one camera): what every policy is shown."""
    cameras = camera_features(root)
    if len(cameras) != 1:
        raise ValueError(f"{Path(root) / INFO_FILE}: expected one camera feature, got {sorted(cameras)}")
    ((key, shape),) = cameras.items()
    if len(shape) != 3 or shape[0] != shape[1]:
        raise ValueError(f"{Path(root) / INFO_FILE}: {key} expected square (S, S, 3) frames, got shape {shape}")
    return int(shape[0])
