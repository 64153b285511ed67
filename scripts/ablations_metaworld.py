#!/usr/bin/env python
"""The paper's ablation tables (V-VIII) on MetaWorld in one command: lerobot_baat.benchmark.ablations."""

import sys

from lerobot_baat.benchmark.ablations import main

if __name__ == "__main__":
    sys.exit(main())
