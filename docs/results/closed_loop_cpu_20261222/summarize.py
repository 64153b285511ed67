"""Session 14's closed-loop table (2026-12-22): baat vs baat_actloss (the action-space loss at weight 1 with expected
decoding) side by side, one harness invocation per training seed (run_s14.sh), on a fresh machine's recording and
tokenizers (run_s14_prep.sh: session 9's commands); plus, where they ran, baat's own checkpoints evaluated with
expected decoding alone, which separates the loss from the decoding, and act added to the same harness outputs
(run_s14_after.sh).
Usage:  python summarize.py OUTPUTS_DIR        (outputs/s14)
Writes summary.md / summary.json / summary.png here; rows whose runs are missing are left out."""

import json
import re
import sys
from pathlib import Path

from lerobot_baat.benchmark.report import paired_lines, plot_mean_success, side_by_side

root = Path(sys.argv[1])
here = Path(__file__).resolve().parent
SEEDS = (1000, 1001)
# row -> (what it is, seed -> its lerobot-eval output folder, seed -> its lerobot-train log or None)
ROWS = {
    "baat": ("BAAT (the harness's recipe: cross-entropy, greedy labels)",
             lambda s: root / f"actloss_s{s}/runs/baat/seed{s}/eval", lambda s: root / f"actloss_s{s}/logs/baat_s{s}_train.log"),
    "baat_expected": ("the same checkpoints, decoding=expected (no retraining)",
                      lambda s: root / f"expected_s{s}/eval", None),
    "baat_actloss": ("BAAT + action-space loss (weight 1) + decoding=expected",
                     lambda s: root / f"actloss_s{s}/runs/baat_actloss/seed{s}/eval",
                     lambda s: root / f"actloss_s{s}/logs/baat_actloss_s{s}_train.log"),
    "act": ("LeRobot ACT (width 128, the harness's recipe; added with --resume)",
            lambda s: root / f"actloss_s{s}/runs/act/seed{s}/eval", lambda s: root / f"actloss_s{s}/logs/act_s{s}_train.log"),
}
PAIRS = [("baat_actloss", "baat"), ("baat_expected", "baat"), ("baat_actloss", "baat_expected"),
         ("baat", "act"), ("baat_expected", "act"), ("baat_actloss", "act")]


def last_logged(log: Path | None, key: str) -> float | None:
    """The last value of `key:` in a lerobot-train log (None when the log or the key is missing)."""
    if log is None or not log.exists():
        return None
    found = re.findall(rf"\b{key}:([0-9.]+)", log.read_text(errors="replace"))
    return float(found[-1]) if found else None


rows, pairs = side_by_side({name: {s: ev(s) for s in SEEDS} for name, (_, ev, _) in ROWS.items()}, PAIRS, "mt50")
for name, r in rows.items():
    what, _, log = ROWS[name]
    r.pop("per_task")
    rows[name] = {
        "what": what, **r,
        "ar_loss": {s: last_logged(log(s) if log else None, "ar_loss" if name != "act" else "loss") for s in r["seeds"]},
        "action_loss": {s: last_logged(log(s) if log else None, "action_loss") for s in r["seeds"]},
    }

tok = {s: json.loads((root / f"tok/seed{s}/tokenizer/metrics.json").read_text()).get("recon_mse_normalized")
       for s in SEEDS if (root / f"tok/seed{s}/tokenizer/metrics.json").exists()}
lines = ["# Session 14 (2026-12-22): the action-space loss and expected decoding, side by side with baat and act", "",
         "MT50 x 10 episodes per training seed (lerobot-eval seeds 1000-1009, 16 of 20 executed), 3000 policy steps at",
         "batch 64, lr 1e-2, the tokenizers of run_s14_prep.sh (held-out MSE "
         + ", ".join(f"{v:.4f} (seed {s})" for s, v in tok.items()) + ").", "",
         "| row | what | MT50 % ± binomial SE (episodes) | per seed | last ar_loss (act: loss) | last action_loss |",
         "|---|---|---:|---|---|---|"]
for name, r in rows.items():
    fmt = lambda d: ", ".join("-" if v is None else f"{v:.3f}" for v in d.values())  # noqa: E731
    lines.append(f"| {name} | {r['what']} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} ({r['episodes']}) "
                 f"| {', '.join(f'{100 * v:.1f}' for v in r['per_seed'].values())} | {fmt(r['ar_loss'])} | {fmt(r['action_loss'])} |")
lines += [""] + paired_lines(pairs)
(here / "summary.md").write_text("\n".join(lines) + "\n")
(here / "summary.json").write_text(json.dumps({"rows": rows, "pairs": pairs, "tokenizer_mse": tok}, indent=2, default=str) + "\n")
if rows:
    plot_mean_success(rows, list(rows), here / "summary.png", "MT50 success, session 14 (2 training seeds)")
print("\n".join(lines))
