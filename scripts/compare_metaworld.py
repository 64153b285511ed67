"""The comparison harness (MetaWorld or ALOHA): BAAT against LeRobot's ACT and Diffusion Policy, the MLP floor and
BAAT's ablation rows, every method through the real CLIs. The code and its documentation:
`lerobot_baat/benchmark/compare/`; `python scripts/compare_metaworld.py --help` lists the flags."""

import sys

from lerobot_baat.benchmark.compare import main

if __name__ == "__main__":
    sys.exit(main())
