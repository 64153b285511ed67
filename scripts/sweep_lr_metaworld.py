"""Learning-rate sweep through the comparison harness. The code and its documentation:
`lerobot_baat/benchmark/sweep_lr.py`; `python scripts/sweep_lr_metaworld.py --help` lists the flags."""

import sys

from lerobot_baat.benchmark.sweep_lr import main

if __name__ == "__main__":
    sys.exit(main())
