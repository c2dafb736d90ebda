"""Render docs/img/scenario_N.png: the top-down view of each scenario at reset (seed 0).

    python docs/scenario_images.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg

from hiril.env import DriveEnv

OUT = Path(__file__).resolve().parent / "img"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for i in range(6):
        env = DriveEnv(f"s{i}", render_mode="rgb_array")
        try:
            env.reset(seed=0)
            mpimg.imsave(OUT / f"scenario_{i}.png", env.render())
        finally:
            env.close()


if __name__ == "__main__":
    main()
