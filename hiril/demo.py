"""Expert-driven demo episode: ``python -m hiril.demo --scenario 0 --out demo.png``.

Runs one seeded episode of the scripted expert on a scenario, writes the rendered
top-down view of its last frame (with the ego's path drawn in) to a PNG, and prints
the episode's success and distance: a look at the task without training anything.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import tyro

from hiril.env import DriveEnv
from hiril.operators.expert import ExpertDriver

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DemoArgs:
    """Expert demo on one scenario."""

    scenario: str = "0"
    """Scenario name (0..5, s0..s5) or path to a spec JSON."""
    out: Path = Path("demo.png")
    """PNG to write."""
    seed: int = 0
    """Episode seed."""


def run_demo(args: DemoArgs) -> dict:
    """Drive one episode with the expert; returns the summary printed by main()."""
    env = DriveEnv(args.scenario, render_mode="rgb_array")
    try:
        env.reset(seed=args.seed)
        expert = ExpertDriver()
        expert.reset(args.seed)
        path, total, info, steps = [], 0.0, {}, 0
        while True:
            scene = env.scene()
            path.append((scene.ego.x, scene.ego.y))
            _, r, term, trunc, info = env.step(expert.act(scene))
            total, steps = total + r, steps + 1
            if term or trunc:
                break
        trail = env.renderer.mark_points(env.render(), path[::3])
        args.out.parent.mkdir(parents=True, exist_ok=True)
        import matplotlib.image as mpimg  # only the demo needs matplotlib

        mpimg.imsave(args.out, trail)
    finally:
        env.close()
    return {"scenario": env.spec_.name, "seed": args.seed, "success": info["success"],
            "collision": info["collision"], "distance_m": round(info["distance_travelled"], 2),
            "steps": steps, "return": round(total, 2), "png": str(args.out)}


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    summary = run_demo(tyro.cli(DemoArgs))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
