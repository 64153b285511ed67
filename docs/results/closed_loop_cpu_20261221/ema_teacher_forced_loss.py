"""Session 12: the AR policy's teacher-forced loss (cross-entropy of eq. 8 on the frozen tokenizer's labels) of
baat_ema's checkpoints, with the raw weights (bit-identical to session 9's baat) and with their weight average,
on the same 1280 training samples (a fixed random draw of the recorded dataset's frames; no held-out split).
Usage (repo root):  PYTHONPATH=. python docs/results/closed_loop_cpu_20261221/ema_teacher_forced_loss.py outputs/s12 outputs/s9
Writes ema_teacher_forced_loss.json here."""

import copy
import json
import sys
from pathlib import Path

import torch
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.policies.factory import make_pre_post_processors

from lerobot_baat.policy.modeling_baat import BAATPolicy

root12, root9 = Path(sys.argv[1]), Path(sys.argv[2])
torch.set_num_threads(1)
result = {}
for seed in (1000, 1001):
    ckpt = root12 / f"ema_s{seed}/runs/baat_ema/seed{seed}/train/checkpoints/last/pretrained_model"
    raw = BAATPolicy.from_pretrained(ckpt)
    averaged = copy.deepcopy(raw)
    averaged._policy_network().load_state_dict(raw.ema.module.state_dict())
    averaged.ema = None
    meta = LeRobotDatasetMetadata("local/metaworld_cpu", root=root9 / "data")
    ds = LeRobotDataset("local/metaworld_cpu", root=root9 / "data",
                        delta_timestamps=resolve_delta_timestamps(raw.config, meta))
    pre, _ = make_pre_post_processors(raw.config, pretrained_path=str(ckpt))
    frames = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0))[:1280].tolist()
    loss = {"raw": 0.0, "ema": 0.0}
    with torch.no_grad():
        for i in range(0, len(frames), 64):
            batch = pre(torch.utils.data.default_collate([ds[j] for j in frames[i : i + 64]]))
            for name, policy in (("raw", raw), ("ema", averaged)):
                policy.eval()
                loss[name] += float(policy.forward(batch)[0]) * 64 / len(frames)
    result[seed] = loss
    print(seed, loss)
(Path(__file__).parent / "ema_teacher_forced_loss.json").write_text(json.dumps(result, indent=1))
