#!/usr/bin/env python
"""Cross-task retrieval in a tokenizer's Z_q (the paper's Fig. 3): lerobot_baat.benchmark.retrieval."""

import sys

from lerobot_baat.benchmark.retrieval import main

if __name__ == "__main__":
    sys.exit(main())
