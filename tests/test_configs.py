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
    assert cfg.steps == stated["steps"] and cfg.batch_size == stated["batch_size"]
    for k, v in stated.get("tokenizer", {}).items():
        assert getattr(cfg.tokenizer, k) == v, k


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
