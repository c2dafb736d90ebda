"""The <= 10% human-step runs (issue 21): one row per run directory, then the mean per arm.

    python docs/results/s0-budget10/data/table.py docs/results/s0-budget10/data/*__*
"""
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def row(run: Path) -> dict:
    eps = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    steps = sum(e["steps"] for e in eps)
    ev = json.loads((run / "eval.json").read_text())["scenarios"]
    noise = json.loads((run / "eval_noise0.05.json").read_text())["scenarios"]
    return {"coll": 100 * np.mean([e["collision"] for e in eps]),
            "per100": [sum(e["collision"] for e in eps[i:i + 100]) for i in range(0, len(eps), 100)],
            "human": 100 * sum(e["human_steps"] for e in eps) / steps,
            "la": sum(e["extra"].get("lookahead_steps", 0) for e in eps),
            "greedy": [100 * ev[str(s)]["success_rate"] for s in range(6)],
            "noise": 100 * np.mean([noise[str(s)]["success_rate"] for s in range(1, 6)])}


arms = defaultdict(list)
print("| run | training collisions | per 100 episodes | human steps | look-ahead steps | S0 / S1 / S2 / S3 / S4 / S5 "
      "greedy | S1-S5, 5% noise |")
print("|---|---|---|---|---|---|---|")
for run in sorted(map(Path, sys.argv[1:])):
    r = row(run)
    arms[run.name.rsplit("__", 1)[0]].append(r)
    print(f"| {run.name} | {r['coll']:.2f}% | {' / '.join(map(str, r['per100']))} | {r['human']:.1f}% | {r['la']:,} | "
          f"{' / '.join(f'{g:.0f}' for g in r['greedy'])} | {r['noise']:.1f}% |")
print()
print("| arm | seeds | training collisions | human steps | S3 / S5 greedy | S1-S5 greedy | S1-S5, 5% noise |")
print("|---|---|---|---|---|---|---|")
for arm, rs in arms.items():
    c = [r["coll"] for r in rs]
    g = np.array([r["greedy"] for r in rs])
    print(f"| {arm} | {len(rs)} | {np.mean(c):.1f} ± {np.std(c):.1f}% | {np.mean([r['human'] for r in rs]):.1f}% | "
          f"{g[:, 3].mean():.0f} / {g[:, 5].mean():.0f} | {g[:, 1:].mean():.1f}% | "
          f"{np.mean([r['noise'] for r in rs]):.1f}% |")
