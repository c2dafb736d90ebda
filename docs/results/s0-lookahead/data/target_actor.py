"""Greedy success of a run's final policy (checkpoints/last.pt) with its online actor and with its
Polyak-averaged target actor (TD3's actor_target, tau = 0.005), on hiril.evaluate's test seeds
(EvalConfig.seed + k). Whether the smoother target actor is the better policy to ship. Run from the
repository root:

    python docs/results/s0-lookahead/data/target_actor.py RUN_DIR SCENARIOS [EPISODES]

SCENARIOS: comma-separated (3,5). Prints one JSON line: scenario -> {online, target} success rate.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from hiril.train.evaluate import EvalConfig, RunDir, env_for_run, greedy_episodes, load_policy


def main() -> None:
    run, scenarios = Path(sys.argv[1]), sys.argv[2].split(",")
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 30
    cfg = RunDir(run).config()
    out = {}
    for s in scenarios:
        env = env_for_run(cfg, s)
        try:
            agent = load_policy(run, "last.pt", env.observation_space.shape, int(env.action_space.shape[0]))
            res = {}
            for which in ("online", "target"):
                if which == "target":
                    agent.actor.load_state_dict(agent.actor_target.state_dict())
                eps = greedy_episodes(env, agent, range(EvalConfig.seed, EvalConfig.seed + n))
                res[which] = sum(bool(e.success) for e in eps) / n
            out[s] = res
        finally:
            env.close()
    print(run.name, json.dumps(out))


if __name__ == "__main__":
    main()
