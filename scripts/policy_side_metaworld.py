"""The AR policy's side of a BAAT checkpoint per task: teacher-forced and open-loop per-factor accuracy on the
dataset's frames beside closed-loop success from lerobot-eval, with their correlation. The code and its
documentation: `lerobot_baat/benchmark/policy_side.py`; `python scripts/policy_side_metaworld.py --help` lists
the flags."""

import sys

from lerobot_baat.benchmark.policy_side import main

if __name__ == "__main__":
    sys.exit(main())
