"""Look-ahead alarms of a trained policy driving S0 greedy with no operator: how often the rollout
predicts a collision, per horizon and re-choice period, and how many of those came true (a real
collision within the horizon). Run from the repository root, on a run directory with checkpoints:

    python docs/results/s0-lookahead/data/false_alarms.py RUN_DIR [CHECKPOINT [EPISODES]]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from hiril.gate.intention import Lookahead
from hiril.train.evaluate import env_for_run, load_policy

run = Path(sys.argv[1])
checkpoint = sys.argv[2] if len(sys.argv) > 2 else "last.pt"
episodes = int(sys.argv[3]) if len(sys.argv) > 3 else 10
env = env_for_run(json.loads((run / "config.json").read_text()), "0")
obs, _ = env.reset(seed=10_000)
agent = load_policy(run, checkpoint, obs.shape, 2)
variants = [(20, 5), (20, 1), (10, 5), (10, 1)]
looks = {v: Lookahead(agent, *v) for v in variants}
alarms: dict[tuple[int, int], list[int]] = {v: [] for v in variants}
collided_at: list[int] = []
steps = 0
for ep in range(episodes):
    obs, _ = env.reset(seed=10_000 + ep)
    road, layout = env.scene().to_dict()["road"], env.layout()
    models = {v: looks[v].model("", ep, road, layout) for v in variants}
    done = False
    while not done:
        a = agent.act(obs[None], explore=False)[0]
        for v in variants:
            if looks[v].collides(models[v], obs, a):
                alarms[v].append(steps)
        obs, _, terminated, truncated, info = env.step(a)
        steps += 1
        done = terminated or truncated
        if info.get("collision"):
            collided_at.append(steps - 1)
print(run.name, checkpoint, "steps", steps, "collisions", len(collided_at))
for (horizon, every), al in alarms.items():
    true = sum(any(0 <= c - s < horizon for c in collided_at) for s in al)
    share = 100 * len(al) / steps
    print(f"horizon {horizon:2d} every {every}: alarms {len(al)} = {share:.1f}% of steps, came true {true}")
