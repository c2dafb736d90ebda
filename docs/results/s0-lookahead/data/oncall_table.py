"""The on-call evaluation (oncall.sh) beside each run's evaluation alone (its eval.json): success per
scenario S1-S5, and the operator's share of the steps. Run from the repository root:

    python docs/results/s0-lookahead/data/oncall_table.py ONCALL_DIR NAME=RUN_DIR [NAME=RUN_DIR ...]

NAME is the run's name in ONCALL_DIR (NAME.json, NAME-la20.json), RUN_DIR holds its eval.json (the
README's command pairs them with the copies under data/).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

SC = ["1", "2", "3", "4", "5"]
oncall = Path(sys.argv[1])
runs = [(name, Path(d)) for name, d in (arg.split("=", 1) for arg in sys.argv[2:])]
print("| run | rule | alone: S1 / S2 / S3 / S4 / S5 | on call: S1 / S2 / S3 / S4 / S5 | S1-S5 alone / on call "
      "| operator's steps (S1-S5) | takeovers / episode |")
print("|---|---|---|---|---|---|---|")
tot: dict[str, list] = {"alone": [], "oncall": [], "share": []}
for name, run in runs:
    alone = json.loads((run / "eval.json").read_text())["scenarios"]
    for f in sorted(oncall.glob(f"{name}*.json")):
        r = json.loads(f.read_text())
        sc = r["scenarios"]
        a = [100 * alone[s]["success_rate"] for s in SC]
        o = [100 * sc[s]["success_rate"] for s in SC]
        share = np.mean([sc[s]["human_step_share"] for s in SC])
        rule = f"tau {r['tau_risk']:.3g}, look-ahead {r['lookahead_steps']}"
        print(f"| {name} | {rule} | {' / '.join(f'{x:.0f}' for x in a)} | {' / '.join(f'{x:.0f}' for x in o)} "
              f"| {np.mean(a):.1f} / {np.mean(o):.1f} | {100 * share:.1f}% "
              f"| {np.mean([sc[s]['takeovers_per_episode'] for s in SC]):.2f} |")
        tot["alone"].append(np.mean(a))
        tot["oncall"].append(np.mean(o))
        tot["share"].append(share)
print(f"\nmean over {len(tot['alone'])} rows: S1-S5 alone {np.mean(tot['alone']):.1f}%, on call "
      f"{np.mean(tot['oncall']):.1f}%, operator's steps {100 * np.mean(tot['share']):.1f}%")
