"""Session 17 (2026-12-22): the main job's checkpoint (CPU preset, replanning every step: run_s17_main.sh) against
itself at the paper's 16 of 20 (run_s17_main_exec16.sh), paired on the same lerobot-eval episodes.
Usage:  python paired_exec16.py MAIN_OUT      (outputs/s17/main: eval/ and eval_exec16/)
Copies both eval_info.json here (eval_every_step/, eval_exec16/) and writes paired_exec16.md."""

import shutil
import sys
from pathlib import Path

from lerobot_baat.benchmark.report import paired_lines, side_by_side

main_out, here = Path(sys.argv[1]), Path(__file__).resolve().parent
for folder, name in (("eval", "eval_every_step"), ("eval_exec16", "eval_exec16")):
    (here / name).mkdir(exist_ok=True)
    shutil.copy(main_out / folder / "eval_info.json", here / name / "eval_info.json")
rows, pairs = side_by_side({"every step": {1000: here / "eval_every_step"}, "16 of 20": {1000: here / "eval_exec16"}},
                           [("every step", "16 of 20")], "mt50")
lines = ["# The main job's checkpoint at both schedules (same lerobot-eval episodes, seeds 1000-1009, MT50 x 10)", "",
         "| schedule | MT50 % ± binomial SE |", "|---|---:|"]
lines += [f"| {n} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} |" for n, r in rows.items()]
lines += [""] + paired_lines(pairs)
(here / "paired_exec16.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
