"""CPU time of one look-ahead (Lookahead.collides: 20 steps, the action re-chosen every 5) on the states
of one S0 episode, with a freshly initialised HiRIL agent. Run from the repository root:

    python docs/results/s0-lookahead/data/lookahead_cost.py
"""

from __future__ import annotations

import time

import numpy as np

from hiril.agents import make_agent
from hiril.env import DriveEnv
from hiril.gate.intention import Lookahead

env = DriveEnv("s0")
obs, _ = env.reset(seed=3)
road, layout = env.scene().to_dict()["road"], env.layout()
states = []
for _ in range(150):
    states.append(obs.copy())
    obs, _, terminated, truncated, _ = env.step(np.array([0.0, 0.3], np.float32))
    if terminated or truncated:
        break
env.close()
la = Lookahead(make_agent("hiril", obs.shape, 2), 20, 5)
model = la.model("", 0, road, layout)
a0 = np.zeros(2, np.float32)
for s in states[:20]:  # warm-up
    la.collides(model, s, a0)
ts = []
for _ in range(3):
    for s in states:
        t = time.thread_time_ns()
        la.collides(model, s, a0)
        ts.append((time.thread_time_ns() - t) / 1e6)
print(f"{len(states)} states; collides CPU ms p50 {np.percentile(ts, 50):.3f} p99 {np.percentile(ts, 99):.3f}")
