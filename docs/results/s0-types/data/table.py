"""Per-run and per-arm figures of this page's runs beside the S0-trained references. Run from the
repository root:

    python docs/results/s0-types/data/table.py

Each run directory holds episodes.jsonl (training), eval.json (greedy, S0-S5, 30 episodes each),
eval_noise0.05.json (S1-S5 under 5% control noise) and eval_roads.json (R1-R3). Prints a Markdown
table, one row per run and one per arm (mean over its runs).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REF = HERE.parents[1] / "s0-lookahead" / "data"
ARMS = {
    "s0_types, look-ahead gain 10": [HERE / f"types-gain10__{s}" for s in range(3)],
    "s0_types, defaults": [HERE / "types__0"],
    "s0_random, look-ahead gain 10": [HERE / f"random-gain10__{s}" for s in range(2)],
    "S0, look-ahead gain 10 (s0-lookahead)": [REF / f"gain10-mid__{s}" for s in range(4)],
    "S0, defaults (s0-lookahead)": [REF / f"hiril__{s}" for s in range(4)],
}
COLS = ("training collisions", "human steps", "S0", "S1", "S2", "S3", "S4", "S5", "S1-S5", "S1-S5, 5% noise",
        "R1", "R2", "R3")


def row(run: Path) -> list[float]:
    eps = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines() if x.strip()]
    ev = json.loads((run / "eval.json").read_text())["scenarios"]
    noise = json.loads((run / "eval_noise0.05.json").read_text())["scenarios"]
    roads = json.loads((run / "eval_roads.json").read_text())["scenarios"]
    s = [100 * ev[k]["success_rate"] for k in "12345"]
    return [100 * float(np.mean([bool(e.get("collision")) for e in eps])),
            100 * sum(e["human_steps"] for e in eps) / sum(e["steps"] for e in eps), 100 * ev["0"]["success_rate"], *s,
            float(np.mean(s)),
            100 * float(np.mean([v["success_rate"] for v in noise.values()])),
            *(100 * roads[k]["success_rate"] for k in ("r1", "r2", "r3"))]


def main() -> None:
    print("| run | " + " | ".join(COLS) + " |")
    print("|---" * (len(COLS) + 1) + "|")
    for arm, runs in ARMS.items():
        rows = [row(r) for r in runs if (r / "eval_roads.json").exists()]
        if not rows:
            continue
        for r, vals in zip(runs, rows):
            print(f"| {r.name} | " + " | ".join(f"{v:.1f}" for v in vals) + " |")
        mean = np.mean(rows, axis=0)
        print(f"| **{arm}, mean of {len(rows)}** | " + " | ".join(f"**{v:.1f}**" for v in mean) + " |")


if __name__ == "__main__":
    main()
