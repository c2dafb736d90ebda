"""Greedy success per arm (mean over its seeds) in one evaluation file of each run, with the runs'
eval.json (no noise, S1-S5) beside it. Run from the repository root:

    D=docs/results/s0-lookahead/data
    python $D/eval_table.py eval_noise0.05.json 1,2,3,4,5 $D/{hiril,gain10,gain1000}__[0-9]
    python $D/eval_table.py eval_roads.json r1,r2,r3 $D/{hiril,gain10,gain1000}__[0-9]

(eval_noise0.05.json: ``hiril.evaluate --run RUN --scenarios 1-5 --episodes 30 --control-noise 0.05``;
eval_roads.json: ``hiril.evaluate --run RUN --scenarios r1,r2,r3 --episodes 30``.)
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

name, scenarios, runs = sys.argv[1], sys.argv[2].split(","), [Path(p) for p in sys.argv[3:]]
arms: dict[str, list[tuple[dict, dict]]] = defaultdict(list)
for run in runs:
    clean = json.loads((run / "eval.json").read_text())["scenarios"]
    other = json.loads((run / name).read_text())["scenarios"]
    arms[run.name.rsplit("__", 1)[0]].append((clean, other))


def mean(pairs: list[tuple[dict, dict]], which: int, scen: list[str]) -> float:
    return 100 * float(np.mean([p[which][s]["success_rate"] for p in pairs for s in scen]))


s15 = [str(k) for k in range(1, 6)]
print(f"| arm | seeds | S1-S5, eval.json | {', '.join(scenarios)} ({name}) | per scenario |")
print("|---|---|---|---|---|")
for arm, pairs in arms.items():
    each = " / ".join(f"{mean(pairs, 1, [s]):.0f}" for s in scenarios)
    print(f"| {arm} | {len(pairs)} | {mean(pairs, 0, s15):.1f}% | {mean(pairs, 1, scenarios):.1f}% | {each}% |")
