"""Expert-driven demo episode: ``python -m hiril.demo --scenario 0 --out demo.png``.

Runs one seeded episode of the scripted expert on a scenario, writes the rendered
top-down view of its last frame (with the ego's path drawn in) to a PNG, and prints
the episode's success and distance: a look at the task without training anything.
``--video DIR`` also films the episode (hiril.env.video; the expert stands in for the human
operator, so every frame says "human drives", and there is no critic, so no DU).
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass
from pathlib import Path

import tyro

from hiril.env import DriveEnv
from hiril.env.video import EpisodeVideo, VideoError, outcome, prepare_video_dir, video_format, video_name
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
    video: Path | None = None
    """Folder (created if missing) for a video of the episode with who drives drawn on; MP4, or GIF
    where no ffmpeg is found. Needs pip install 'hiril[video]'."""


def run_demo(args: DemoArgs) -> dict:
    """Drive one episode with the expert; returns the summary printed by main(). A --video that
    cannot be written raises VideoError before the episode."""
    fmt = video_format() if args.video is not None else None
    video_dir = prepare_video_dir(args.video) if args.video is not None else None
    env = DriveEnv(args.scenario, render_mode="rgb_array")
    video = None
    try:
        env.reset(seed=args.seed)
        if video_dir is not None:
            name = env.spec_.name
            video = EpisodeVideo(video_dir / video_name(name, 0, args.seed, fmt), fmt, env.metadata["render_fps"],
                                 scenario=name, episode=0, seed=args.seed, risk_name=None, tau=None)
        expert = ExpertDriver()
        expert.reset(args.seed)
        path, total, info, steps = [], 0.0, {}, 0
        while True:
            scene = env.scene()
            path.append((scene.ego.x, scene.ego.y))
            if video is not None:
                video.add(env, "human", None)
            _, r, term, trunc, info = env.step(expert.act(scene))
            total, steps = total + r, steps + 1
            if term or trunc:
                break
        if video is not None:
            video.add(env, None, None, outcome=outcome(info))
        trail = env.renderer.mark_points(env.render(), path[::3])
        args.out.parent.mkdir(parents=True, exist_ok=True)
        import matplotlib.image as mpimg  # only the demo needs matplotlib

        mpimg.imsave(args.out, trail)
    finally:
        if video is not None:
            video.close()
        env.close()
    summary = {"scenario": env.spec_.name, "seed": args.seed, "success": info["success"],
               "collision": info["collision"], "distance_m": round(info["distance_travelled"], 2),
               "steps": steps, "return": round(total, 2), "png": str(args.out)}
    if video is not None:
        summary.update(video=str(video.path), frames=video.frames)
    return summary


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        summary = run_demo(tyro.cli(DemoArgs, args=argv))
    except VideoError as e:  # one line and exit 2, as for a bad option
        print(f"hiril.demo: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
