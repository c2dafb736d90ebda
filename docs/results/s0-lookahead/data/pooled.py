"""Look-ahead (gain 10, today's placement) against the rule off, pooled over both runtimes and both
placements: per-seed training collisions and greedy success, each arm's mean, and a two-sided
permutation test of the difference in means (every split of the pooled seeds into two groups of the
arms' sizes when there are few enough, else 20,000 random splits, seeded). Run from the repository root:

    python docs/results/s0-lookahead/data/pooled.py

Runs (each a directory under data/ with episodes.jsonl, eval.json, eval_noise0.05.json, eval_roads.json):
the look-ahead's gain10-mid__0-3 (embedded), dist-gain10-mid__0-5 (distributed, local inference),
dist-gate-gain10-mid__1-5 (distributed, --inference gate); the rule off: hiril__0-3 (embedded
defaults), dist-off__0-3 (distributed, local inference). Prints three tables (the look-ahead against
the rule off; the look-ahead's local placement against the gate's; the two placements again with the
learner's rate-limiter fix of 9e7a5e3, dist-fix-gain10-mid__1-4 and dist-fix-gate-gain10-mid__1-3,
kept out of the first two) and ends with one JSON line.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent
LOCAL = [f"dist-gain10-mid__{s}" for s in range(6)]  # the look-ahead, --inference local (the default)
GATE = [f"dist-gate-gain10-mid__{s}" for s in range(1, 6)]  # the look-ahead, --inference gate
ARMS = {
    "look-ahead": [f"gain10-mid__{s}" for s in range(4)] + LOCAL + GATE,
    "off": ["hiril__0", "hiril__1", "hiril__2", "hiril__3", "dist-off__0", "dist-off__1", "dist-off__2", "dist-off__3"],
}
PLACEMENTS = {"--inference local": LOCAL, "--inference gate": GATE}
FIXED = {"--inference local, fixed": [f"dist-fix-gain10-mid__{s}" for s in range(1, 5)],
         "--inference gate, fixed": [f"dist-fix-gate-gain10-mid__{s}" for s in range(1, 4)]}


def metrics(run: Path) -> dict[str, float]:
    rows = [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines() if line.strip()]
    ev = json.loads((run / "eval.json").read_text())["scenarios"]
    noise = json.loads((run / "eval_noise0.05.json").read_text())["scenarios"]
    roads = json.loads((run / "eval_roads.json").read_text())["scenarios"]
    return {
        "training collisions %": 100 * float(np.mean([bool(r.get("collision")) for r in rows])),
        "human steps %": 100 * sum(r["human_steps"] for r in rows) / sum(r["steps"] for r in rows),
        "S3 %": 100 * ev["3"]["success_rate"], "S5 %": 100 * ev["5"]["success_rate"],
        "S1-S5 %": 100 * float(np.mean([ev[s]["success_rate"] for s in "12345"])),
        "S1-S5, 5% noise %": 100 * float(np.mean([v["success_rate"] for v in noise.values()])),
        "R1-R3 %": 100 * float(np.mean([v["success_rate"] for v in roads.values()])),
    }


def perm_p(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, draws: int = 20_000) -> float:
    pooled, n = np.concatenate([a, b]), len(a)
    obs = abs(a.mean() - b.mean())
    if len(pooled) <= 20:
        splits = [np.array(c) for c in itertools.combinations(range(len(pooled)), n)]
    else:
        splits = [rng.permutation(len(pooled))[:n] for _ in range(draws)]
    hits = 0
    for idx in splits:
        mask = np.zeros(len(pooled), bool)
        mask[idx] = True
        hits += abs(pooled[mask].mean() - pooled[~mask].mean()) >= obs - 1e-12
    return hits / len(splits)


def compare(arms: dict[str, list[str]], rng: np.random.Generator) -> dict[str, object]:
    """One markdown table of two arms' means ± sd and the permutation p; its figures as a dict."""
    (na, ra), (nb, rb) = arms.items()
    per = {arm: [metrics(DATA / r) for r in runs if (DATA / r).exists()] for arm, runs in arms.items()}
    out: dict[str, object] = {"seeds": {arm: len(v) for arm, v in per.items()}}
    print(f"| metric | {na} ({len(per[na])} runs) | {nb} ({len(per[nb])} runs) | p (permutation) |")
    print("|---|---|---|---|")
    for key in per[nb][0]:
        a = np.array([m[key] for m in per[na]])
        b = np.array([m[key] for m in per[nb]])
        p = perm_p(a, b, rng)
        out[key] = {na: round(a.mean(), 2), nb: round(b.mean(), 2), "p": round(p, 4)}
        print(f"| {key} | {a.mean():.1f} ± {a.std(ddof=1):.1f} | {b.mean():.1f} ± {b.std(ddof=1):.1f} | {p:.3f} |")
    return out


def main() -> None:
    rng = np.random.default_rng(0)
    out = {"look-ahead vs off": compare(ARMS, rng)}
    print("\nThe look-ahead's two placements in the distributed runtime:\n")
    out["placement"] = compare(PLACEMENTS, rng)
    print("\nThe two placements after the rate-limiter fix (9e7a5e3 and later):\n")
    out["placement, fixed"] = compare(FIXED, rng)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
