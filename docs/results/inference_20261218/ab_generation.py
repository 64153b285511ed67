"""A/B of FactorizedARTransformer.generate at batch 1 (CPU preset size, one thread): the version at git REV
(default c2724c0, before the maskless step and the stacked heads) against the working tree, same weights,
alternating calls in one process so that load on the machine hits both alike.

    python docs/results/inference_20261218/ab_generation.py [REV]
"""

import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from lerobot_baat.policy import ar_transformer as new

rev = sys.argv[1] if len(sys.argv) > 1 else "c2724c0"
src = subprocess.run(["git", "show", f"{rev}:lerobot_baat/policy/ar_transformer.py"], check=True,
                     capture_output=True, text=True).stdout
path = Path(tempfile.mkdtemp()) / "ar_old.py"
path.write_text(src)
spec = importlib.util.spec_from_file_location("ar_old", path)
old = importlib.util.module_from_spec(spec)
spec.loader.exec_module(old)

torch.set_num_threads(1)
kw = dict(levels=(8, 5, 5, 5), num_slots=16, d_model=128, n_layers=2, n_heads=4, dim_feedforward=512, dropout=0.0,
          max_prefix_len=8)
torch.manual_seed(0)
a = old.FactorizedARTransformer(**kw).eval()
b = new.FactorizedARTransformer(**kw).eval()
b.load_state_dict(a.state_dict())
prefix = torch.randn(1, 3, 128)
for _ in range(20):
    a.generate(prefix), b.generate(prefix)
ta, tb = [], []
for i in range(300):
    for m, ts in ((a, ta), (b, tb)) if i % 2 else ((b, tb), (a, ta)):
        s = time.perf_counter()
        m.generate(prefix)
        ts.append(time.perf_counter() - s)
print(f"{rev}: {statistics.median(ta) * 1e3:.2f} ms, working tree: {statistics.median(tb) * 1e3:.2f} ms per chunk "
      f"(ratio {statistics.median(tb) / statistics.median(ta):.3f}, median of 300 each)")
pb = torch.randn(64, 3, 128)
print("same greedy labels on 64 random prefixes:", torch.equal(a.generate(pb), b.generate(pb)))
