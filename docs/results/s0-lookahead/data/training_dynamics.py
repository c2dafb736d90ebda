"""What the workers did in training, per quarter of a distributed run (100 episodes each), from its
transitions.log: steps, the share the look-ahead alone gave to a station, the human-driven share,
takeovers (onsets of Delta), mean DU(s, a_RL) on the policy's steps, collisions, and the weights lag
(in versions, as weight_lag.py counts it). For setting the two placements of the look-ahead
(--inference local / gate) side by side. Run from the repository root:

    python docs/results/s0-lookahead/data/training_dynamics.py RUN_DIR [RUN_DIR ...]

Prints one table per run and ends with one JSON line (per run, per quarter).
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import msgspec
import numpy as np

from hiril.agents.options import LearnConfig
from hiril.learner.service import LearnerConfig
from hiril.transport.messages import Transition, TransitionMessage
from hiril.transport.translog import read_records

PUBLISH_EVERY, LEARNING_STARTS = LearnerConfig.publish_every, LearnConfig.learning_starts  # the runs' defaults
FIELDS = ("steps", "lookahead %", "human %", "takeovers", "DU rl x1e3", "collisions", "lag p50")


def quarters(run: Path) -> list[dict[str, float]]:
    dec = msgspec.msgpack.Decoder(TransitionMessage)
    rows = [m for m in (dec.decode(p) for _, p in read_records(run / "transitions.log")) if isinstance(m, Transition)]
    ep_order: dict[tuple[str, int], int] = {}  # (worker, episode) -> finished-episode rank, the runs' episode count
    for m in rows:
        if m.terminated or m.truncated:
            ep_order.setdefault((m.worker, m.episode), len(ep_order))
    prev: dict[str, int] = {}
    acc: dict[int, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for i, m in enumerate(rows):
        rank = ep_order.get((m.worker, m.episode))
        if rank is None:  # an episode the run stopped in
            continue
        q = acc[min(rank // 100, 3)]
        q["lookahead"].append(bool(m.lookahead))
        q["human"].append(m.source == "human")
        q["onset"].append(m.delta == 1 and prev.get(m.worker, 0) == 0 and m.source == "human")
        if m.source == "rl":
            q["du"].append(m.du_rl)
        if m.terminated or m.truncated:
            q["collision"].append(bool(m.info.get("collision")))
        if i >= LEARNING_STARTS:
            q["lag"].append((i - LEARNING_STARTS) / PUBLISH_EVERY - m.weight_version)
        prev[m.worker] = m.delta
    out = []
    for k in sorted(acc):
        q = acc[k]
        out.append({"steps": len(q["human"]), "lookahead %": 100 * float(np.mean(q["lookahead"])),
                    "human %": 100 * float(np.mean(q["human"])), "takeovers": int(np.sum(q["onset"])),
                    "DU rl x1e3": 1e3 * float(np.mean(q["du"])), "collisions": int(np.sum(q["collision"])),
                    "lag p50": float(np.percentile(q["lag"], 50)) if q["lag"] else float("nan")})
    return out


def main() -> None:
    res = {}
    for arg in sys.argv[1:]:
        run = Path(arg)
        res[run.name] = qs = quarters(run)
        print(f"\n{run}\n| episodes | " + " | ".join(FIELDS) + " |\n" + "|---" * (len(FIELDS) + 1) + "|")
        for k, q in enumerate(qs):
            print(f"| {100 * k}-{100 * k + 99} | " + " | ".join(f"{q[f]:.2f}" if isinstance(q[f], float) else str(q[f])
                                                         for f in FIELDS) + " |")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
