"""The look-ahead's alarms of one checkpoint driving S0 with no operator: how many steps raise one,
how many came true (a real collision within the 20-step horizon), how many real collisions an
alarm preceded, and where the predicted partner started (its lane and side, by the observation).
``--share X`` sets hiril.gate.intention.ALONGSIDE_SHARE (where a vehicle alongside is put; ~0 is
the placement before 2026-12-24), so both placements are measured by the same code. ``--traffic
idm`` rolls the other vehicles by IDM instead of constant velocity (``--lookahead-traffic``, added
2026-12-25; the rows before have constant velocity), ``--scenario`` drives another scenario than S0
(its first ``--episodes`` evaluation seeds, 10,000 on). Run from the repository root:

    python docs/results/s0-lookahead/data/alarm_kinds.py RUN_DIR [--checkpoint last.pt]
        [--episodes 5] [--explore] [--share 0.5] [--traffic constant] [--scenario 0]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import hiril.gate.intention as intention
from hiril.gate.intention import Lookahead, ego_from_obs, traffic_from_obs
from hiril.train.evaluate import env_for_run, load_policy

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("run", type=Path)
ap.add_argument("--checkpoint", default="last.pt")
ap.add_argument("--episodes", type=int, default=5)
ap.add_argument("--explore", action="store_true", help="drive with the exploration noise of Eq. (21)")
ap.add_argument("--share", type=float, default=intention.ALONGSIDE_SHARE)
ap.add_argument("--traffic", choices=intention.TRAFFIC_MODELS, default="constant")
ap.add_argument("--scenario", default="0")
args = ap.parse_args()
intention.ALONGSIDE_SHARE = args.share
env = env_for_run(json.loads((args.run / "config.json").read_text()), args.scenario)
obs, _ = env.reset(seed=10_000)
agent = load_policy(args.run, args.checkpoint, obs.shape, 2)
look = Lookahead(agent, 20, 5, args.traffic)
partner: dict[str, int] = {}
_first_overlap = intention.first_overlap


def spy(*a):  # noqa: ANN001, ANN202 - records which rolled vehicle the predicted collision is with
    k = _first_overlap(*a)
    if k is not None:
        partner["k"] = k
    return k


intention.first_overlap = spy
kinds: Counter[str] = Counter()
alarms, collisions, steps = [], [], 0
for ep in range(args.episodes):
    obs, _ = env.reset(seed=10_000 + ep)
    model = look.model("", ep, env.scene().to_dict()["road"], env.layout())
    done = False
    while not done:
        a = agent.act(obs[None], explore=args.explore)[0]
        partner.clear()
        if look.collides(model, obs, a):
            ego = ego_from_obs(obs, model.road, model.lay, model.goal_s, model.goal_distance, model.headings)
            v = traffic_from_obs(obs, ego, model.road, model.lay, model.headings)[partner["k"]]
            kinds[("own lane " if v.lane == model.road.lane_of(ego.d) else "other lane ")
                  + ("ahead" if v.s > ego.s else "behind")] += 1
            alarms.append(steps)
        obs, _, terminated, truncated, info = env.step(a)
        steps += 1
        done = terminated or truncated
        if info.get("collision"):
            collisions.append(steps - 1)
came_true = sum(any(0 <= c - s < 20 for c in collisions) for s in alarms)
caught = sum(any(0 <= c - s < 20 for s in alarms) for c in collisions)
# lead: steps from the first alarm of the 20 before a collision to it, per caught collision (the rows
# from before 2026-12-25 have neither it nor traffic and scenario: constant velocity on S0)
extra = {"traffic": args.traffic, "scenario": args.scenario,
         "lead": [c - min(s for s in alarms if 0 <= c - s < 20) for c in collisions
                  if any(0 <= c - s < 20 for s in alarms)]}
print(json.dumps({"run": args.run.name, "checkpoint": args.checkpoint, "explore": args.explore, "share": args.share,
                  **extra,
                  "steps": steps, "alarms": len(alarms), "alarm_pct": round(100 * len(alarms) / steps, 1),
                  "came_true": came_true, "collisions": len(collisions), "caught": caught,
                  "partners": dict(kinds.most_common())}))
