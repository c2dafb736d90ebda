"""Training collisions and human-driven steps per 50-episode window, HiRIL with and without the
look-ahead takeover, mean over seeds (thin lines: each seed). Run from the repository root:

    python docs/results/s0-lookahead/data/plot.py OUT.png LABEL=RUNS_ROOT/ARM [LABEL=RUNS_ROOT/ARM ...]

(each ARM's runs are RUNS_ROOT/ARM__SEED).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

out = Path(sys.argv[1])
arms = [a.split("=", 1) for a in sys.argv[2:]]
colours = ["tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange"]
W = 50
fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
for (label, where), colour in zip(arms, colours):
    path = Path(where)
    runs = sorted(path.parent.glob(f"{path.name}__*"))
    coll, human = [], []
    for r in runs:
        rows = {}
        for line in open(r / "episodes.jsonl"):
            d = json.loads(line)
            rows[d["episode"]] = d  # the last row per episode
        eps = [rows[k] for k in sorted(rows)][:400]
        c = [100 * np.mean([e["collision"] for e in eps[i:i + W]]) for i in range(0, len(eps), W)]
        h = [100 * sum(e["human_steps"] for e in eps[i:i + W]) / sum(e["steps"] for e in eps[i:i + W])
             for i in range(0, len(eps), W)]
        coll.append(c)
        human.append(h)
        x = np.arange(len(c)) * W + W / 2
        axes[0].plot(x, c, color=colour, alpha=0.25, lw=1)
        axes[1].plot(x, h, color=colour, alpha=0.25, lw=1)
    n = min(map(len, coll))
    x = np.arange(n) * W + W / 2
    axes[0].plot(x, np.mean([c[:n] for c in coll], axis=0), color=colour, lw=2, label=f"{label}, {len(runs)} seeds")
    axes[1].plot(x, np.mean([h[:n] for h in human], axis=0), color=colour, lw=2, label=label)
axes[0].set_ylabel(f"training collisions per {W} episodes (%)")
axes[1].set_ylabel(f"human-driven steps per {W} episodes (%)")
for ax in axes:
    ax.set_xlabel("episode")
    ax.grid(alpha=0.3)
axes[0].legend()
fig.tight_layout()
out.parent.mkdir(parents=True, exist_ok=True)
fig.savefig(out, dpi=110)
print(out)
