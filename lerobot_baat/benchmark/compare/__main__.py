"""`python -m lerobot_baat.benchmark.compare`: the comparison harness (as scripts/compare_metaworld.py)."""

import sys

from lerobot_baat.benchmark.compare import main

sys.exit(main())
