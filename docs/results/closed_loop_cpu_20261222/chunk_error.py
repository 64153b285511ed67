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
BAAT_ROWS = ("baat", "baat_actloss")
BAAT_KEYS = ("cross_entropy", "teacher_forced_action_l1", "generated_greedy_l1", "generated_expected_l1")


def valid_l1(tok, pred, chunk, valid) -> float:
    """Mean |n(pred) - n(chunk)| over the batch's valid steps, n the BAAT tokenizer's normalization."""
    err = (tok.normalize(pred.float()) - tok.normalize(chunk.float())).abs().mean(-1)  # (B, H)
    return float((err * valid).sum() / valid.sum())


result = {}
for seed in (1000, 1001):
    ckpts = {m: root / f"actloss_s{seed}/runs/{m}/seed{seed}/train/checkpoints/last/pretrained_model" for m in (*BAAT_ROWS, "act")}
    baat = {m: BAATPolicy.from_pretrained(ckpts[m]).eval() for m in BAAT_ROWS if ckpts[m].exists()}
    if not baat:
        continue
    first = next(iter(baat.values()))
    tok = first.tokenizer  # the seed's tokenizer (both BAAT rows were trained on it): ACT's chunks in its units too
    meta = LeRobotDatasetMetadata(repo_id, root=data_root)
    ds = LeRobotDataset(repo_id, root=data_root, delta_timestamps=resolve_delta_timestamps(first.config, meta))  # a_{t-1}, a_t..
    frames = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0))[:1280].tolist()
    frames = frames[: len(frames) // 64 * 64]  # whole batches of 64
    w = 64 / len(frames)
    pre = {m: make_pre_post_processors(p.config, pretrained_path=str(ckpts[m]))[0] for m, p in baat.items()}
    act = ACTPolicy.from_pretrained(ckpts["act"]).eval() if ckpts["act"].exists() else None
    act_pre, act_post = make_pre_post_processors(act.config, pretrained_path=str(ckpts["act"])) if act else (None, None)
    sums = {m: dict.fromkeys(BAAT_KEYS, 0.0) for m in baat}
    act_total = 0.0
    with torch.no_grad():
        for i in range(0, len(frames), 64):
            raw = torch.utils.data.default_collate([ds[j] for j in frames[i : i + 64]])
            for m, policy in baat.items():
                batch = pre[m](dict(raw))
                history, history_mask, chunk, valid = policy._split_action_window(batch)
                ptok = policy.tokenizer
                labels = ptok.encode(chunk)  # the tokenizer's own labels of these chunks
                logits = policy.ar(policy._encode_observation(batch), labels)
                ce, _ = policy.ar.loss(logits, labels)
                sums[m]["cross_entropy"] += float(ce) * w
                sums[m]["teacher_forced_action_l1"] += float(action_space_loss(ptok, logits, chunk, valid, history, history_mask)) * w
                gen, probs = policy.predict_labels(batch, return_probs=True)
                for key, z in (("generated_greedy_l1", ptok.labels_to_coords(gen)), ("generated_expected_l1", ptok.expected_coords(probs))):
                    sums[m][key] += valid_l1(ptok, ptok.decode_coords(z, history, history_mask), chunk, valid) * w
            if act is not None:
                obs = act_pre({k: v for k, v in raw.items() if k.startswith("observation") or k == "task"})
                pred = act_post(act.predict_action_chunk(obs))  # (B, 20, D) raw
                act_total += valid_l1(tok, pred, raw["action"][:, 1:], ~raw["action_is_pad"][:, 1:]) * w
    for m in baat:
        result[f"{m}_s{seed}"] = sums[m]
        print(m, seed, {k: round(v, 4) for k, v in sums[m].items()})
    if act is not None:
        result[f"act_s{seed}"] = {"generated_l1": act_total}
        print("act", seed, round(act_total, 4))
(Path(__file__).parent / f"{out_name}.json").write_text(json.dumps(result, indent=1) + "\n")
