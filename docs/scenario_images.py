"""Render docs/img/scenario_N.png (S0-S5), docs/img/scenario_rN.png (the held-out roads R1-R3) and
docs/img/city_cN.png (C1-C4): the top-down view of each
scenario at reset (seed 0); a city picture shows its route from the start to past the goal line, the
network's streets and junctions around it, and the signals' stop lines in their colour at that moment.

    python docs/scenario_images.py            # C1, C2 and C4 need the [city] extra (sumo-rl)
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg

from hiril.env import DriveEnv

OUT = Path(__file__).resolve().parent / "img"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, png in [(f"s{i}", f"scenario_{i}.png") for i in range(6)] + [
            (f"r{i}", f"scenario_r{i}.png") for i in range(1, 4)]:
        env = DriveEnv(name, render_mode="rgb_array")
        try:
            env.reset(seed=0)
            mpimg.imsave(OUT / png, env.render())
        finally:
            env.close()
    for name in ("c1", "c2", "c3", "c4"):
        env = DriveEnv(name, render_mode="rgb_array")
        try:
            env.reset(seed=0)
            mpimg.imsave(OUT / f"city_{name}.png", env.render())
        finally:
            env.close()


if __name__ == "__main__":
    main()
