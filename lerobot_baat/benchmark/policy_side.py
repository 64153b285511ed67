"""The AR policy's side of a BAAT checkpoint, task by task: how well it predicts the tokens of the
demonstrations (teacher-forced and open-loop, on the dataset's frames) beside how often it succeeds in closed
loop (``lerobot-eval``), with their correlation over the tasks.

    python scripts/policy_side_metaworld.py --policy_path=RUN/train/checkpoints/last/pretrained_model \
        --dataset_root=DIR --repo_id=ID --eval greedy=RUN/eval [--eval sampled=OTHER/eval] --tasks=mt50 \
        [--max_episodes_per_task=3] [--frame_stride=1] --out=OUT

For each recorded frame of a task (every ``--frame_stride``-th frame of up to ``--max_episodes_per_task``
episodes; the recorder's ``meta/baat_record_seeds.json`` names each episode's task), the frame's action chunk is
encoded by the checkpoint's own frozen tokenizer (as its training labelled it: the chunk padded as LeRobot pads
past an episode's end), and:

* teacher-forced accuracy: ``BAATPolicy.forward`` with those labels (``LABELS_KEY``): the argmax of each factor
  given the true labels of every earlier slot, per factor over the slots the tokenizer's ``label_mask`` keeps,
  and the AR loss (NLL per label);
* open-loop accuracy: ``BAATPolicy.predict_labels`` (the checkpoint's own decoding, greedy unless its config
  says otherwise) against the same labels: each slot conditioned on the policy's own earlier predictions, so the
  gap to the teacher-forced accuracy is what its errors compound to inside one chunk.

Each ``--eval NAME=DIR`` is a ``lerobot-eval`` output of the same checkpoint (``eval_info.json`` under DIR); in a
comparison-harness output they are ``runs/baat/seed<S>/eval`` (greedy, the preset) and
``runs/baat_sampled/seed<S>/eval`` (the same checkpoint, sampled). The tables put each task's accuracies beside
its success under each NAME, then Pearson's r and Spearman's rho over the tasks (scipy), each with its two-sided p.

The policy never trained on a held-out recording (``lerobot-baat-record-metaworld`` with another
``--base_seed``): pass its folder as ``--dataset_root`` to measure the accuracies off the training frames.

Outputs in ``--out``: ``policy_side.md`` (the tables and the command) and ``policy_side.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_baat.benchmark import embodiments

logger = logging.getLogger(__name__)


def episodes_by_task(dataset_root: str | Path, max_episodes_per_task: int | None = None) -> dict[str, list[int]]:
    """task name -> its recorded episode indices (the first ``max_episodes_per_task`` of each), from the
    recorder's seeds file."""
    if max_episodes_per_task is not None and max_episodes_per_task < 1:
        raise ValueError(f"max_episodes_per_task: expected an integer >= 1 or None, got {max_episodes_per_task}")
    out: dict[str, list[int]] = defaultdict(list)
    for rec in embodiments.read_seeds_file(dataset_root)["episodes"]:
        if max_episodes_per_task is None or len(out[rec["task"]]) < max_episodes_per_task:
            out[rec["task"]].append(int(rec["episode_index"]))
    return dict(sorted(out.items()))


def parse_evals(items: list[str]) -> dict[str, Path]:
    """``NAME=DIR`` items (``--eval``) -> {name: folder}; a ValueError naming the flag otherwise."""
    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path or name in out:
            raise ValueError(f"--eval: expected NAME=DIR with a name of its own, got {item!r}")
        out[name] = Path(path)
    return out


class _Sums:
    """Running sums of one task's per-factor hits over kept slots, and of its NLL over frames."""

    def __init__(self, num_factors: int):
        self.frames, self.slots, self.nll = 0, 0, 0.0
        self.teacher = np.zeros(num_factors)
        self.open_loop = np.zeros(num_factors)

    def result(self) -> dict:
        return {"frames": self.frames, "slots": self.slots, "nll": self.nll / self.frames,
                "teacher_forced_acc": (self.teacher / self.slots).tolist(),
                "open_loop_acc": (self.open_loop / self.slots).tolist()}


@torch.no_grad()
def label_accuracy(policy, preprocessor, repo_id: str, root: str | Path, by_task: dict[str, list[int]],
                   frame_stride: int = 1, batch_size: int = 256, num_workers: int = 0) -> dict[str, dict]:
    """task -> {"frames", "slots" (kept label slots), "nll" (the AR loss, mean per frame), "teacher_forced_acc" and
    "open_loop_acc" (M floats: per factor, over the kept slots)} of a BAAT policy (eval mode) on the frames of
    ``by_task``'s episodes (every ``frame_stride``-th)."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps

    from lerobot_baat.policy.token_cache import LABELS_KEY

    if frame_stride < 1:
        raise ValueError(f"frame_stride: expected an integer >= 1, got {frame_stride}")
    episodes = sorted(e for eps in by_task.values() for e in eps)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    ds = LeRobotDataset(repo_id, root=root, episodes=episodes,
                        delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    frame_episode = np.asarray(ds.hf_dataset["episode_index"])
    tokenizer = policy.tokenizer
    out = {}
    for task, task_episodes in tqdm(by_task.items(), desc="label accuracy", unit="task"):
        rows = np.flatnonzero(np.isin(frame_episode, task_episodes))[::frame_stride]
        loader = torch.utils.data.DataLoader(torch.utils.data.Subset(ds, rows.tolist()), batch_size=batch_size,
                                             num_workers=num_workers)
        sums = _Sums(tokenizer.config.num_factors)
        for raw in loader:
            batch = preprocessor(raw)
            chunk = policy.split_action_window(batch)[2]  # (B, H, A) raw actions, padded as training saw them
            labels = tokenizer.encode(chunk).long()  # (B, L, M)
            mask = tokenizer.label_mask(labels)
            mask = torch.ones(labels.shape[:2], dtype=torch.bool) if mask is None else mask.bool()  # (B, L)
            kept = int(mask.sum())
            _, stats = policy.forward({**batch, LABELS_KEY: labels})
            predicted = policy.predict_labels(batch)  # (B, L, M)
            sums.teacher += kept * np.array([stats[f"acc_f{m}"] for m in range(labels.shape[-1])])
            sums.open_loop += ((predicted == labels) & mask[..., None]).sum(dim=(0, 1)).cpu().numpy()
            sums.nll += stats["ar_loss"] * len(labels)
            sums.frames += len(labels)
            sums.slots += kept
        out[task] = sums.result()
    return out


def correlation(x: list[float], y: list[float]) -> dict:
    """Pearson's r and Spearman's rho of paired values, each with scipy's two-sided p (None where a side is
    constant, or there are fewer than 3 pairs)."""
    from scipy.stats import pearsonr, spearmanr

    out = {"n": len(x), "pearson_r": None, "pearson_p": None, "spearman_rho": None, "spearman_p": None}
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return out
    r, p = pearsonr(x, y)
    rho, p_rho = spearmanr(x, y)
    out.update(pearson_r=float(r), pearson_p=float(p), spearman_rho=float(rho), spearman_p=float(p_rho))
    return out


def policy_side(accuracy: dict[str, dict], success: dict[str, dict[str, dict]]) -> dict:
    """The tables' numbers: per task its accuracies and each eval's success; per eval, over the tasks both cover,
    the correlation of its success with the mean teacher-forced and the mean open-loop accuracy.

    accuracy: label_accuracy's result; success: eval name -> report.load_eval_info's result."""
    tasks = {}
    for task, a in accuracy.items():
        tasks[task] = {**a, "teacher_forced_mean": float(np.mean(a["teacher_forced_acc"])),
                       "open_loop_mean": float(np.mean(a["open_loop_acc"])),
                       "success": {name: s[task]["success_rate"] for name, s in success.items() if task in s},
                       "episodes": {name: s[task]["n_episodes"] for name, s in success.items() if task in s}}
    corr = {}
    for name in success:
        common = [t for t in tasks if name in tasks[t]["success"]]
        y = [tasks[t]["success"][name] for t in common]
        corr[name] = {kind: correlation([tasks[t][f"{kind}_mean"] for t in common], y)
                      for kind in ("teacher_forced", "open_loop")}
    return {"tasks": tasks, "correlation": corr}


def _r(c: dict, key: str) -> str:
    return "-" if c[key] is None else f"{c[key]:+.2f} (p {c[key.split('_')[0] + '_p']:.2g})"


def markdown(doc: dict, command: str) -> str:
    tasks, names = doc["tasks"], list(doc["correlation"])
    m = len(next(iter(tasks.values()))["teacher_forced_acc"]) if tasks else 0
    stride, per_task = doc["frame_stride"], doc["max_episodes_per_task"]
    frames = ("every frame" if stride == 1 else f"every {stride}th frame") + " of " + (
        "all episodes" if per_task is None else f"up to {per_task} episodes") + " per task"
    lines = ["# The policy's side, task by task", "", f"    {command}", "",
             f"- checkpoint: {doc['policy_path']}", f"- frames: {doc['dataset_root']} ({frames})",
             *(f"- success `{n}`: {p}" for n, p in doc["evals"].items()), "",
             "Teacher-forced (TF): each factor's argmax given the true labels of the earlier slots; open-loop (OL): the "
             "checkpoint's own decoding against the same labels. Accuracies in %, per factor f0..f{} and their mean; "
             "NLL per label.".format(m - 1), "",
             "| task | frames | TF " + " / ".join(f"f{i}" for i in range(m)) + " | TF mean | OL mean | NLL | "
             + " | ".join(f"success `{n}` (%)" for n in names) + " |",
             "|---|---:|---:|---:|---:|---:|" + "---:|" * len(names)]
    for task, t in sorted(tasks.items(), key=lambda kv: kv[1]["teacher_forced_mean"]):
        succ = " | ".join("-" if n not in t["success"] else f"{100 * t['success'][n]:.0f}" for n in names)
        lines.append(f"| {task} | {t['frames']} | {' / '.join(f'{100 * a:.0f}' for a in t['teacher_forced_acc'])} "
                     f"| {100 * t['teacher_forced_mean']:.1f} | {100 * t['open_loop_mean']:.1f} | {t['nll']:.3f} | {succ} |")
    if tasks:
        mean = lambda key: 100 * float(np.mean([t[key] for t in tasks.values()]))  # noqa: E731
        lines.append(f"| **mean** | {sum(t['frames'] for t in tasks.values())} | - | **{mean('teacher_forced_mean'):.1f}** "
                     f"| **{mean('open_loop_mean'):.1f}** | - | " + " | ".join(
                         "-" if not any(n in t["success"] for t in tasks.values()) else
                         f"**{100 * float(np.mean([t['success'][n] for t in tasks.values() if n in t['success']])):.1f}**"
                         for n in names) + " |")
    lines += ["", "Correlation over the tasks of each success column with the mean accuracy (Pearson r / Spearman rho, "
                  "two-sided p):", "", "| success | tasks | TF: r | TF: rho | OL: r | OL: rho |", "|---|---:|---:|---:|---:|---:|"]
    for name, c in doc["correlation"].items():
        tf, ol = c["teacher_forced"], c["open_loop"]
        lines.append(f"| `{name}` | {tf['n']} | {_r(tf, 'pearson_r')} | {_r(tf, 'spearman_rho')} | {_r(ol, 'pearson_r')} "
                     f"| {_r(ol, 'spearman_rho')} |")
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy_path", required=True, type=Path, help="a BAAT pretrained_model folder")
    p.add_argument("--dataset_root", required=True, type=Path, help="a recording (lerobot-baat-record-metaworld/-aloha)")
    p.add_argument("--repo_id", default=None, help="its repo id (default: the recording's)")
    p.add_argument("--eval", action="append", default=[], metavar="NAME=DIR",
                   help="a lerobot-eval output of this checkpoint, its success column NAME (repeatable)")
    p.add_argument("--tasks", default=None, help="the evaluated --env.task (default: the embodiment's, e.g. mt50)")
    p.add_argument("--max_episodes_per_task", type=int, default=None, help="episodes per task whose frames are scored")
    p.add_argument("--frame_stride", type=int, default=1, help="score every k-th frame of those episodes")
    p.add_argument("--batch_size", type=int, default=256)
    p.add_argument("--num_workers", type=int, default=0, help="DataLoader workers reading the frames")
    p.add_argument("--out", required=True, type=Path, help="output folder (written: policy_side.md / .json)")
    return p


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", force=True)
    args = build_parser().parse_args(argv)
    from lerobot_baat.benchmark.closed_loop import load_policy
    from lerobot_baat.benchmark.report import load_eval_info

    evals = parse_evals(args.eval)
    seeds = embodiments.read_seeds_file(args.dataset_root, "--dataset_root")
    embodiment = embodiments.embodiment_of_seeds(seeds, args.dataset_root)
    tasks = args.tasks or embodiment.default_tasks
    success = {name: load_eval_info(d, tasks, embodiment) for name, d in evals.items()}  # before the long part
    if not (args.policy_path / "config.json").is_file():
        raise FileNotFoundError(f"--policy_path: expected a pretrained_model folder with config.json, got "
                                f"{str(args.policy_path)!r}")
    policy, pre = load_policy(args.policy_path)
    by_task = episodes_by_task(args.dataset_root, args.max_episodes_per_task)
    accuracy = label_accuracy(policy, pre, args.repo_id or seeds["repo_id"], args.dataset_root, by_task,
                              args.frame_stride, args.batch_size, args.num_workers)
    doc = {"policy_path": str(args.policy_path), "dataset_root": str(args.dataset_root), "tasks_evaluated": tasks,
           "max_episodes_per_task": args.max_episodes_per_task, "frame_stride": args.frame_stride,
           "evals": {n: str(d) for n, d in evals.items()}, **policy_side(accuracy, success)}
    command = shlex.join([Path(sys.argv[0]).name if argv is None else "policy_side", *(sys.argv[1:] if argv is None else argv)])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "policy_side.json").write_text(json.dumps({"command": command, **doc}, indent=2))
    (args.out / "policy_side.md").write_text(markdown(doc, command))
    print((args.out / "policy_side.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
