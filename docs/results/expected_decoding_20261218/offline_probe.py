"""Run as: python docs/results/expected_decoding_20261218/offline_probe.py CHECKPOINT (seed 1000: outputs/s5/compare/runs/baat/seed1000/train/checkpoints/003000/pretrained_model).
Offline: greedy AR labels -> argmax coords vs probability-weighted coords, decoded chunk error vs the demo's chunk."""
import torch, sys
from pathlib import Path
torch.set_num_threads(1)
from lerobot_baat.benchmark.latency import load_policy
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ck = Path(sys.argv[1])
pol, pre, post = load_policy(ck, "cpu")
ar, tok = pol.ar, pol.tokenizer
H = tok.config.horizon if hasattr(tok.config, "horizon") else 20
eps = list(range(0, 500, 10))  # one demo per task-ish
ds = LeRobotDataset("local/metaworld_cpu", root="outputs/s5/data", episodes=eps, download_videos=False)
import numpy as np
idx = np.random.default_rng(0).choice(len(ds), 600, replace=False)
err_a, err_e = [], []
levels = torch.tensor(ar.levels)
with torch.no_grad():
    for i in idx:
        item = ds[int(i)]
        ep = item["episode_index"].item()
        fr = item["frame_index"].item()
        if int(i) + H - 1 >= len(ds) or ds[int(i) + H - 1]["episode_index"].item() != ep: continue
        b = pre({k: item[k] for k in ("observation.state", "observation.environment_state")} | {"task": item["task"]})
        prefix = pol._encode_observation(b)
        # generate with probabilities
        probs = []
        orig_pick = ar._pick
        def pick(h, stacked, *a, **k):
            lg = ar._stacked_logits(h, stacked)
            probs.append(lg.softmax(-1))
            return orig_pick(h, stacked, *a, **k)
        ar._pick = pick
        labels = ar.generate(prefix)
        ar._pick = orig_pick
        p = torch.stack(probs, 1)  # (1, L, M, Kmax)
        kmax = p.shape[-1]
        grid = torch.minimum(torch.arange(16)[:, None], levels[None, :] - 1)[None]  # (1, L, M)
        table = tok.labels_to_coords(grid)[0, :kmax]  # (Kmax, M)
        z_e = (p * table.T[None, None]).sum(-1)
        z_a = tok.labels_to_coords(labels)
        hist = ds[int(i) - 1]["action"][None] if fr > 0 else None
        ca = tok.decode_coords(z_a, hist, num_steps=pol.config.decoder_inference_steps)
        ce = tok.decode_coords(z_e, hist, num_steps=pol.config.decoder_inference_steps)
        gt = torch.stack([ds[int(i) + t]["action"] for t in range(H)])[None]
        if gt.dim() == 4: gt = gt[:, :, 0]
        n = lambda x: tok.normalize(x)
        err_a.append(((n(ca) - n(gt)) ** 2).mean().item()); err_e.append(((n(ce) - n(gt)) ** 2).mean().item())
print(f"n={len(err_a)} argmax MSE {np.mean(err_a):.4f}  expected MSE {np.mean(err_e):.4f}  (first 16 steps matter in closed loop)")
