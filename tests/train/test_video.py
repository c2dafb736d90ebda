"""Episode videos (hiril.env.video): hiril.evaluate --video and hiril.demo --video write one decodable
file per filmed episode, a frame per state (steps + 1) with who drives and the risk gauge drawn on;
GIF where no ffmpeg is found; a --video that cannot be written stops before any episode.

Runs are untrained agents saved as checkpoints (their greedy episodes leave the road within ~100 steps)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("imageio_ffmpeg", reason="imageio-ffmpeg is not installed (pip install -e '.[dev]' has it)")

import imageio.v2 as iio  # noqa: E402

from hiril.env.video import (  # noqa: E402
    GAUGE_H,
    GAUGE_W,
    SOURCE_COLOURS,
    FrameInfo,
    VideoError,
    draw_overlay,
    even_size,
    gauge_box,
    gauge_fraction,
    video_format,
)
from hiril.train import evaluate as ev  # noqa: E402
from hiril.train.evaluate import EvalConfig, evaluate  # noqa: E402

TAU = 0.05
RUN_CFG = {"obs": "kinematic", "obs_gaps": True, "obs_slots": "lanes"}


def _make_run(path: Path, algo: str) -> Path:
    """A run directory holding an untrained ``algo`` agent as checkpoints/last.pt, trained (as it
    were) with the budget threshold at tau = TAU."""
    from hiril.agents import make_agent
    from hiril.env.drive_env import EnvConfig
    from hiril.env.observation import kinematic_size

    intervention = {"threshold": "budget", "tau_risk": 0.1}
    (path / "checkpoints").mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"algo": algo, **RUN_CFG, "intervention": intervention}))
    agent = make_agent(algo, (kinematic_size(EnvConfig().k_nearest),), 2)
    torch.save({"agent": agent.state_dict(), "episode": 0, "threshold": {"log_tau": math.log(TAU), "steps": 0},
                "config": {"intervention": intervention}}, path / "checkpoints" / "last.pt")
    return path


@pytest.fixture(scope="module")
def hiril_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _make_run(tmp_path_factory.mktemp("video") / "hiril", "hiril")


@pytest.fixture(scope="module")
def td3_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _make_run(tmp_path_factory.mktemp("video") / "td3", "td3")


def _frames(path: Path) -> np.ndarray:
    """Every frame of a video file [N, H, W, 3]."""
    if path.suffix == ".gif":
        import imageio.v3 as iio3

        return iio3.imread(path, index=None)[..., :3]
    with iio.get_reader(path) as r:
        return np.stack([f for f in r.iter_data()])


def _raw_first_frame(run: Path, scenario: str, seed: int) -> np.ndarray:
    """The env's own render of the state after reset(seed), no overlay."""
    env = ev.env_for_run(RUN_CFG, scenario, render_mode="rgb_array")
    try:
        env.reset(seed=seed)
        return env.render()
    finally:
        env.close()


def _steps_without_video(run: Path, scenario: str, seed: int) -> int:
    env = ev.env_for_run(RUN_CFG, scenario)
    try:
        agent = ev.load_policy(run, "last.pt", env.observation_space.shape, 2)
        return ev.greedy_episode(env, agent, seed).steps
    finally:
        env.close()


def _no_env(*_args, **_kwargs):
    raise AssertionError("an env was built: the evaluation started before --video was checked")


def test_evaluate_films_each_episode_as_a_decodable_mp4_with_the_overlay(hiril_run: Path, tmp_path: Path) -> None:
    vdir = tmp_path / "videos" / "new"  # created with its parent
    cfg = dict(run=hiril_run, scenarios="0,1", episodes=2, progress=False)
    out = evaluate(EvalConfig(**cfg, video=vdir, video_episodes=1, out=tmp_path / "with.json"))
    plain = evaluate(EvalConfig(**cfg, out=tmp_path / "without.json"))
    assert out["scenarios"] == plain["scenarios"], "filming changed the evaluation"
    assert sorted(p.name for p in vdir.iterdir()) == ["s0__ep000__seed10000.mp4", "s1__ep000__seed10000.mp4"]
    assert [(v["scenario"], v["episode"]) for v in out["videos"]] == [("0", 0), ("1", 0)]
    for scen in ("0", "1"):
        frames = _frames(vdir / f"s{scen}__ep000__seed10000.mp4")
        steps = _steps_without_video(hiril_run, scen, 10_000)
        assert len(frames) == steps + 1, "a frame per state: after reset and after every step"
        raw = _raw_first_frame(hiril_run, scen, 10_000)
        assert frames.shape[1:] == (*even_size(*raw.shape[:2]), 3)
        first = frames[0, :raw.shape[0], :raw.shape[1]].astype(int)
        r0, r1, c0, c1 = gauge_box()
        assert np.abs(first[r0:r1, c0:c1] - raw[r0:r1, c0:c1]).mean() > 30, "no gauge drawn where it belongs"
        h, w = raw.shape[:2]
        assert np.abs(first[h // 2:, w // 2:] - raw[h // 2:, w // 2:]).mean() < 4, "the road view is not the render"


def test_the_overlay_says_rl_drives_with_du_and_tau_and_td3_has_no_du(
        hiril_run: Path, td3_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import hiril.env.video as video

    seen: list[FrameInfo] = []

    def spy(frame: np.ndarray, info: FrameInfo) -> np.ndarray:
        seen.append(info)
        return draw_overlay(frame, info)

    monkeypatch.setattr(video, "draw_overlay", spy)
    evaluate(EvalConfig(run=hiril_run, scenarios="0", episodes=1, video=tmp_path / "h", progress=False,
                        out=tmp_path / "h.json"))
    *steps, last = seen
    assert steps and all(i.source == "rl" and i.risk_name == "DU" and i.risk > 0 for i in steps)
    assert all(i.tau == pytest.approx(TAU) for i in seen), "the gauge is centred on the checkpoint's tau"
    assert [i.step for i in seen] == list(range(len(seen)))
    assert last.source is None and last.risk is None and last.outcome in ("off road", "collision", "time out")
    seen.clear()
    evaluate(EvalConfig(run=td3_run, scenarios="0", episodes=1, video=tmp_path / "t", progress=False,
                        out=tmp_path / "t.json"))
    assert seen and all(i.risk_name is None and i.risk is None and i.tau is None for i in seen)


def test_without_ffmpeg_the_videos_are_gifs(hiril_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import imageio_ffmpeg

    def no_ffmpeg() -> str:
        raise RuntimeError("No ffmpeg exe could be found.")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", no_ffmpeg)
    assert video_format() == "gif"
    vdir = tmp_path / "gif"
    evaluate(EvalConfig(run=hiril_run, scenarios="1", episodes=1, video=vdir, progress=False, out=tmp_path / "e.json"))
    assert [p.name for p in vdir.iterdir()] == ["s1__ep000__seed10000.gif"]
    frames = _frames(vdir / "s1__ep000__seed10000.gif")
    raw = _raw_first_frame(hiril_run, "1", 10_000)
    assert len(frames) == _steps_without_video(hiril_run, "1", 10_000) + 1
    assert frames.shape[1:] == (*even_size(*raw.shape[:2]), 3)
    r0, r1, c0, c1 = gauge_box()
    assert np.abs(frames[0, r0:r1, c0:c1].astype(int) - raw[r0:r1, c0:c1]).mean() > 30


def test_a_video_path_that_is_a_file_stops_before_any_episode(
        hiril_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    taken = tmp_path / "taken.mp4"
    taken.write_text("not a folder")
    monkeypatch.setattr(ev, "env_for_run", _no_env)
    with pytest.raises(VideoError, match="is an existing file, not a folder"):
        evaluate(EvalConfig(run=hiril_run, scenarios="0", episodes=1, video=taken, progress=False))
    monkeypatch.undo()
    out = subprocess.run([sys.executable, "-m", "hiril.evaluate", "--run", str(hiril_run), "--scenarios", "0",
                          "--episodes", "1", "--video", str(taken), "--no-progress"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "--video" in out.stderr and "existing file" in out.stderr and "Traceback" not in out.stderr
    assert not (hiril_run / "eval.json").exists()


def test_video_without_imageio_names_what_to_install_before_any_episode(
        hiril_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "imageio", None)  # import imageio raises ImportError
    monkeypatch.setattr(ev, "env_for_run", _no_env)
    with pytest.raises(VideoError, match=r"pip install 'hiril\[video\]'"):
        evaluate(EvalConfig(run=hiril_run, scenarios="0", episodes=1, video=tmp_path / "v", progress=False))
    assert not (tmp_path / "v").exists()


def test_video_options_are_checked() -> None:
    with pytest.raises(ValueError, match="--video-episodes 3 exceeds --episodes 2"):
        EvalConfig(run=Path("r"), episodes=2, video=Path("v"), video_episodes=3)
    with pytest.raises(ValueError, match="video_episodes must be >= 1"):
        EvalConfig(run=Path("r"), video=Path("v"), video_episodes=0)
    with pytest.raises(ValueError, match="--video-episodes 2 applies only with --video DIR"):
        EvalConfig(run=Path("r"), episodes=5, video_episodes=2)
    assert EvalConfig(run=Path("r"), episodes=5, video=Path("v"), video_episodes=5).video_episodes == 5


def test_demo_films_the_expert_as_the_human_driver(tmp_path: Path) -> None:
    from hiril.demo import DemoArgs, run_demo

    summary = run_demo(DemoArgs(scenario="0", out=tmp_path / "demo.png", video=tmp_path / "v"))
    frames = _frames(Path(summary["video"]))
    assert Path(summary["video"]).name == "s0__ep000__seed0.mp4"
    assert len(frames) == summary["steps"] + 1 == summary["frames"]
    assert (tmp_path / "demo.png").exists()


# ---------------------------------------------------------------- the overlay itself


def test_every_source_of_the_gate_has_a_chip_colour() -> None:
    from hiril.gate.decision import SOURCES

    assert set(SOURCE_COLOURS) == set(SOURCES)


def test_the_gauge_is_log_scaled_two_decades_either_side_of_tau() -> None:
    assert gauge_fraction(TAU, TAU) == pytest.approx(0.5)
    assert gauge_fraction(TAU * 10, TAU) == pytest.approx(0.75)
    assert gauge_fraction(TAU / 10, TAU) == pytest.approx(0.25)
    assert gauge_fraction(TAU * 1e3, TAU) == 1.0 and gauge_fraction(TAU / 1e3, TAU) == 0.0
    assert gauge_fraction(0.0, TAU) == 0.0


def test_the_gauge_fills_green_below_tau_and_red_above_it() -> None:
    frame = np.full((120, 300, 3), 90, np.uint8)
    r0, r1, c0, c1 = gauge_box()
    row = (r0 + r1) // 2
    base = dict(scenario="s0", episode=0, seed=0, step=3, max_steps=400, t_s=0.3, speed_mps=5.0, source="rl",
                risk_name="DU", tau=TAU)
    low = draw_overlay(frame, FrameInfo(**base, risk=TAU / 10))[row, c0:c1].astype(int)
    high = draw_overlay(frame, FrameInfo(**base, risk=TAU * 10))[row, c0:c1].astype(int)
    green = (low[:, 1] > low[:, 0] + 60).nonzero()[0]
    red = (high[:, 0] > high[:, 1] + 60).nonzero()[0]
    assert green.min() == 0 and abs(len(green) - 0.25 * GAUGE_W) <= 2
    assert red.min() == 0 and abs(len(red) - 0.75 * GAUGE_W) <= 3  # the tau tick crosses the red bar
    none = draw_overlay(frame, FrameInfo(**{**base, "risk_name": None, "tau": None}, risk=None))
    assert not (none[r0:r0 + GAUGE_H, c0:c1, 1].astype(int) - none[r0:r0 + GAUGE_H, c0:c1, 0] > 60).any()
    assert draw_overlay(frame, FrameInfo(**base, risk=TAU)).shape == (120, 300, 3)
    assert draw_overlay(frame[:, :299], FrameInfo(**base, risk=TAU)).shape == (120, 300, 3)  # padded to even
