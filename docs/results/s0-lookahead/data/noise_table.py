"""Greedy success on S1-S5 with and without 5% control noise, per arm (mean over seeds), from each
run's eval.json (no noise) and eval_noise0.05.json (``hiril.evaluate --run RUN_DIR --scenarios 1-5
--episodes 30 --control-noise 0.05``). Run from the repository root:

    python docs/results/s0-lookahead/data/noise_table.py docs/results/s0-lookahead/data/{hiril,gain10,gain1000}__[0-9]
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

runs = [Path(p) for p in sys.argv[1:]]
arms: dict[str, list[tuple[dict, dict]]] = defaultdict(list)
for run in runs:
    clean = json.loads((run / "eval.json").read_text())["scenarios"]
    noisy = json.loads((run / "eval_noise0.05.json").read_text())["scenarios"]
    arms[run.name.rsplit("__", 1)[0]].append((clean, noisy))
print("| arm | seeds | S1-S5 mean, no noise | S1-S5 mean, 5% noise | S3 / S5, 5% noise |")
print("|---|---|---|---|---|")


def mean(pairs: list[tuple[dict, dict]], which: int, scen: list[str]) -> float:
    return 100 * float(np.mean([p[which][s]["success_rate"] for p in pairs for s in scen]))


for arm, pairs in arms.items():
    s15 = [str(k) for k in range(1, 6)]
    print(f"| {arm} | {len(pairs)} | {mean(pairs, 0, s15):.1f}% | {mean(pairs, 1, s15):.1f}% | "
          f"{mean(pairs, 1, ['3']):.0f} / {mean(pairs, 1, ['5']):.0f}% |")
