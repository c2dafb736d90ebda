"""Cost probe of Table A3: seconds per 200 env steps of hiril.train's loop for one algorithm.

    python -m hiril.experiments.cost --algo hiril --steps 500 [hiril.train options ...]

Runs hiril.train's Trainer (one torch thread, the expert operator; TD3 has none) in a
temporary run directory until learning starts (untimed), then times whole episodes until at
least ``--steps`` env steps are done: the SUMO step, the policy, the risk gate, the operator
and the updates (one per step at the default UTD). Prints one JSON line. One algorithm per
process, because a process has one libsumo; ``hiril.experiments.paper cost`` runs the four in turn.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time


def measure(algo: str, steps: int, seed: int = 0, extra: list[str] | None = None) -> dict:
    import tyro

    from hiril.train.config import TrainConfig
    from hiril.train.loop import Trainer

    with tempfile.TemporaryDirectory(prefix="hiril-cost-") as tmp:
        cfg = tyro.cli(TrainConfig, args=["--algo", algo, "--seed", str(seed), "--operator", "expert", "--threads", "1",
                                          "--episodes", "1000000", "--run-dir", tmp, "--no-progress",
                                          "--eval-every", "0", *(extra or [])])
        trainer = Trainer(cfg)
        try:
            while trainer.total_steps < cfg.learn.learning_starts:
                trainer.run_episode()
            start_steps, start_eps, t0 = trainer.total_steps, trainer.episode, time.perf_counter()
            while trainer.total_steps - start_steps < steps:
                trainer.run_episode()
            wall = time.perf_counter() - t0
            done, episodes = trainer.total_steps - start_steps, trainer.episode - start_eps
        finally:
            trainer.close()
    return {"algo": algo, "steps": done, "episodes": episodes, "wall_s": round(wall, 3),
            "s_per_200_steps": 200 * wall / done}



def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", required=True, choices=("hiril", "hula", "iarl", "td3"))
    p.add_argument("--steps", type=int, default=500, help="timed env steps (whole episodes, at least this many)")
    p.add_argument("--seed", type=int, default=0)
    args, extra = p.parse_known_args(argv)
    if args.steps < 1:
        p.error(f"--steps must be >= 1, got {args.steps}")
    print(json.dumps(measure(args.algo, args.steps, args.seed, extra)))


if __name__ == "__main__":
    main()
