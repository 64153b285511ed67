"""lerobot-baat: BAAT (Behavior-Aligned Action Tokenization) as a LeRobot policy plugin.

Importing this package registers, in LeRobot's registries:
- the policy type `baat` (`BAATConfig`; LeRobot finds `BAATPolicy` in `modeling_baat` and
  `make_baat_pre_post_processors` in `processor_baat` by its naming convention),
- the LR scheduler `baat_two_stage`,
- the environment types `metaworld_state` and `aloha_state`,
- the robot type `baat_sim`, a driver-free simulated robot for `lerobot-rollout`,
- the policy type `mlp_bc`, a plain MLP behaviour-cloning floor for the MetaWorld comparison.
It also makes LeRobot 0.6.x read a sample's windows one column at a time (`lerobot_baat.dataset_reading`).
The tokenizer kinds (`BAATTokenizer`, `BinTokenizer`, `FastTokenizer`, `OATTokenizer`) register under `ActionTokenizer` when imported here.
LeRobot imports it automatically through the `lerobot_policy_baat` shim module.
"""

try:
    import lerobot  # noqa: F401
except ImportError as err:  # pragma: no cover - a packaging error, not a runtime path
    raise ImportError("lerobot_baat needs LeRobot: pip install 'lerobot[training]>=0.6.1,<0.7'") from err

from lerobot_baat import dataset_reading  # noqa: F401  (LeRobot 0.6.1 reads windows a column at a time)
from lerobot_baat.baselines.mlp_bc.configuration_mlp_bc import MLPBCConfig
from lerobot_baat.benchmark.envs.aloha_state import AlohaStateEnvConfig
from lerobot_baat.benchmark.envs.metaworld_state import MetaworldStateEnvConfig
from lerobot_baat.benchmark.sim_robot import BAATSimConfig
from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.processor_baat import make_baat_pre_post_processors
from lerobot_baat.policy.schedulers import BAATTwoStageSchedulerConfig
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
from lerobot_baat.tokenizer.base import ActionTokenizer
from lerobot_baat.tokenizer.bin_tokenizer import BinTokenizer
from lerobot_baat.tokenizer.config import (
    BAATTokenizerConfig,
    BinTokenizerConfig,
    FastTokenizerConfig,
    OATTokenizerConfig,
    TokenizerConfig,
)
from lerobot_baat.tokenizer.fast_tokenizer import FastTokenizer
from lerobot_baat.tokenizer.fsq import FSQ
from lerobot_baat.tokenizer.oat_tokenizer import OATTokenizer


def __getattr__(name: str):
    # The policy class pulls in torchvision; import it on first use, as LeRobot's factory does.
    if name == "BAATPolicy":
        from lerobot_baat.policy.modeling_baat import BAATPolicy

        return BAATPolicy
    raise AttributeError(name)


__all__ = [
    "FSQ",
    "ActionTokenizer",
    "AlohaStateEnvConfig",
    "BAATConfig",
    "BAATPolicy",
    "BAATSimConfig",
    "BAATTokenizer",
    "BAATTokenizerConfig",
    "BAATTwoStageSchedulerConfig",
    "BinTokenizer",
    "BinTokenizerConfig",
    "FastTokenizer",
    "FastTokenizerConfig",
    "MLPBCConfig",
    "MetaworldStateEnvConfig",
    "OATTokenizer",
    "OATTokenizerConfig",
    "TokenizerConfig",
    "make_baat_pre_post_processors",
]
