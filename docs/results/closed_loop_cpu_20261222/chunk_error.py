"""Session 14: how far from the demonstration is the chunk each checkpoint would execute, on 1280 training samples
(a fixed random draw of the recorded frames; no held-out split)? For baat's and baat_actloss's checkpoints of both
training seeds: the teacher-forced cross-entropy of eq. (8), the teacher-forced action-space loss
(`action_space_loss`: L1 of the chunk decoded from the expected coordinates, normalized units), and the L1 of the
chunk the policy generates from the observation alone (its own labels, history = the demonstrated a_{t-1}),
decoded greedy and expected. For act's checkpoints, the L1 of the chunk it predicts (its own processors, raw
actions), in the same units (the BAAT tokenizer's normalization of that seed), on the same frames.
Usage (repo root):  PYTHONPATH=. python docs/results/closed_loop_cpu_20261222/chunk_error.py outputs/s14 [DATA_ROOT REPO_ID NAME]
(default: the training dataset outputs/s14/data, local/metaworld_cpu, chunk_error; e.g. outputs/s14/heldout
local/metaworld_heldout chunk_error_heldout for demonstrations recorded with other seeds, which no policy trained on;
labels are always the tokenizer's own encoding of each chunk, never a training dataset's label cache).
Writes NAME.json here."""

import json
import sys
from pathlib import Path

import torch
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors

from lerobot_baat.policy.action_loss import action_space_loss
from lerobot_baat.policy.modeling_baat import BAATPolicy

root = Path(sys.argv[1])
data_root, repo_id, out_name = (Path(sys.argv[2]), sys.argv[3], sys.argv[4]) if len(sys.argv) > 4 else (root / "data", "local/metaworld_cpu", "chunk_error")
torch.set_num_threads(1)
result = {}
for seed in (1000, 1001):
    for method in ("baat", "baat_actloss"):
        ckpt = root / f"actloss_s{seed}/runs/{method}/seed{seed}/train/checkpoints/last/pretrained_model"
        if not ckpt.exists():
            continue
        policy = BAATPolicy.from_pretrained(ckpt)
        policy.eval()
        meta = LeRobotDatasetMetadata(repo_id, root=data_root)
        ds = LeRobotDataset(repo_id, root=data_root, delta_timestamps=resolve_delta_timestamps(policy.config, meta))
        pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
        frames = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0))[:1280].tolist()
        frames = frames[: len(frames) // 64 * 64]  # whole batches of 64
        tok = policy.tokenizer
        sums = {"cross_entropy": 0.0, "teacher_forced_action_l1": 0.0, "generated_greedy_l1": 0.0, "generated_expected_l1": 0.0}
        with torch.no_grad():
            for i in range(0, len(frames), 64):
                batch = pre(torch.utils.data.default_collate([ds[j] for j in frames[i : i + 64]]))
                history, history_mask, chunk, valid = policy._split_action_window(batch)
                labels = tok.encode(chunk)  # the tokenizer's own labels of these chunks
                logits = policy.ar(policy._encode_observation(batch), labels)
                ce, _ = policy.ar.loss(logits, labels)
                w = 64 / len(frames)
                sums["cross_entropy"] += float(ce) * w
                sums["teacher_forced_action_l1"] += float(action_space_loss(tok, logits, chunk, valid, history, history_mask)) * w
                gen, probs = policy.predict_labels(batch, return_probs=True)
                for name, z in (("generated_greedy_l1", tok.labels_to_coords(gen)), ("generated_expected_l1", tok.expected_coords(probs))):
                    err = (tok.normalize(tok.decode_coords(z, history, history_mask)) - tok.normalize(chunk)).abs().mean(-1)
                    sums[name] += float((err * valid).sum() / valid.sum()) * w
        result[f"{method}_s{seed}"] = sums
        print(method, seed, {k: round(v, 4) for k, v in sums.items()})
    act_ckpt = root / f"actloss_s{seed}/runs/act/seed{seed}/train/checkpoints/last/pretrained_model"
    if act_ckpt.exists():
        act = ACTPolicy.from_pretrained(act_ckpt)
        act.eval()
        act_pre, act_post = make_pre_post_processors(act.config, pretrained_path=str(act_ckpt))
        total = 0.0
        with torch.no_grad():
            for i in range(0, len(frames), 64):
                raw = torch.utils.data.default_collate([ds[j] for j in frames[i : i + 64]])  # BAAT's window: a_{t-1}, a_t..
                chunk = raw["action"][:, 1:].float()
                valid = ~raw["action_is_pad"][:, 1:]
                obs = act_pre({k: v for k, v in raw.items() if k.startswith("observation") or k == "task"})
                pred = act_post(act.predict_action_chunk(obs))  # (B, 20, D) raw
                err = (tok.normalize(pred.float()) - tok.normalize(chunk)).abs().mean(-1)
                total += float((err * valid).sum() / valid.sum()) * 64 / len(frames)
        result[f"act_s{seed}"] = {"generated_l1": total}
        print("act", seed, round(total, 4))
(Path(__file__).parent / f"{out_name}.json").write_text(json.dumps(result, indent=1) + "\n")
