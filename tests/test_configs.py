"""Every shipped config file parses into its dataclass with the values it states (GPU ones included)."""

from pathlib import Path

import draccus
import pytest
import yaml

import lerobot_baat  # noqa: F401  (registers baat, metaworld_state)
from lerobot_baat.tokenizer.train import TrainTokenizerConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("tokenizer_*.yaml")), ids=lambda p: p.name)
def test_tokenizer_configs_parse(path):
    cfg = draccus.parse(TrainTokenizerConfig, config_path=str(path), args=["--dataset.repo_id=x", "--output_dir=out"])
    stated = yaml.safe_load(path.read_text())
    for k, v in stated.items():
        if k != "tokenizer":
            assert getattr(cfg, k) == v, k
    for k, v in stated.get("tokenizer", {}).items():
        assert getattr(cfg.tokenizer, k) == v, k


def field_defaults(cls) -> dict:
    import dataclasses

    return {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
            for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING}


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_presets_state_only_what_they_change(path):
    """The dataclass defaults are the recipe: a preset states a field only to change it (a restated default
    would hide which values are the preset's own)."""
    from lerobot_baat.policy.configuration_baat import BAATConfig
    from lerobot_baat.tokenizer.config import TokenizerConfig

    stated = yaml.safe_load(path.read_text())
    sections = [(field_defaults(TrainTokenizerConfig), {k: v for k, v in stated.items() if k != "tokenizer"})]
    if "policy" in stated:
        sections = [(field_defaults(BAATConfig), {k: v for k, v in stated["policy"].items() if k != "tokenizer"})]
    tokenizer = (stated.get("policy") or stated).get("tokenizer") or {}
    tokenizer_class = TokenizerConfig.get_choice_class(tokenizer.get("type", "baat"))
    sections.append((field_defaults(tokenizer_class), {k: v for k, v in tokenizer.items() if k != "type"}))
    restated = [k for defaults, values in sections for k, v in values.items()
                if k in defaults and getattr(defaults[k], "value", defaults[k]) == v
                and not (isinstance(v, bool) != isinstance(defaults[k], bool))]
    assert restated == [], f"{path.name} restates defaults: {restated}"


@pytest.mark.parametrize(
    "path", sorted([*CONFIGS.glob("baat_*.yaml"), *CONFIGS.glob("gpu_*.yaml")]), ids=lambda p: p.name
)
def test_train_configs_parse(path):
    from lerobot.configs.train import TrainPipelineConfig

    args = [] if "dataset" in yaml.safe_load(path.read_text()) else ["--dataset.repo_id=local/x"]
    cfg = draccus.parse(TrainPipelineConfig, config_path=str(path), args=args)
    stated = yaml.safe_load(path.read_text())
    assert cfg.policy.type == "baat" and cfg.steps == stated["steps"]
    for k, v in stated["policy"].items():
        if k in ("type", "tokenizer"):
            continue
        assert getattr(cfg.policy, k) == v, k
    for k, v in stated["policy"].get("tokenizer", {}).items():
        assert getattr(cfg.policy.tokenizer, k) == v, k
    if "env" in stated:
        assert cfg.env.type == stated["env"]["type"]
