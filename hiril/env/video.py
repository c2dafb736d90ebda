"""Episode videos: the ``rgb_array`` view of DriveEnv with who drives, the risk gauge and the
episode's figures drawn on, one file per episode (``python -m hiril.evaluate --video DIR``,
``python -m hiril.demo --video DIR``).

Each frame is a state: frame 0 the state after reset, frame t the state before step t + 1,
the last frame the state the episode ended in (so an episode of T steps has T + 1 frames).
Frame t shows the risk score of the action about to be taken there (DU(s_t, a_t) of Eq. (16)-(20)
for HiRIL, Var_tau Z(s_t, a_t) for HULA) on a log gauge centred on tau_risk, and who drives it
(rl, human or fallback: hiril.gate.decision.SOURCES); the last frame names the outcome instead.

Writers: MP4 (H.264, yuv420p) through imageio-ffmpeg, or, where no ffmpeg executable is found,
an animated GIF through Pillow. Both come with ``pip install 'hiril[video]'`` (imageio,
imageio-ffmpeg; Pillow is matplotlib's dependency). imageio is imported only by
:func:`video_format`, so the env package does not need it.
"""

from __future__ import annotations

import functools
import logging
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

INSTALL = "pip install 'hiril[video]' (imageio and imageio-ffmpeg)"
SOURCE_COLOURS = {"rl": (40, 120, 220), "human": (230, 130, 20), "fallback": (200, 40, 40)}
"""Chip colour of who drives a frame; the keys are hiril.gate.decision.SOURCES (tests/train/test_video.py)."""
END_COLOUR = (110, 110, 110)
GAUGE_DECADES = 2.0
"""The gauge spans tau * 10^-2 .. tau * 10^2 (log scale), tau in the middle."""
GAUGE_CENTRE_NO_TAU = 1e-2
"""The gauge's centre where the threshold is unknown (then no tau tick is drawn)."""
MP4_QUALITY = 4
"""imageio-ffmpeg quality 1-10 (libx264 CRF = 51 * (1 - q / 10) = 30): a 40 s episode stays well under 1 MB."""

# The box in the top-left corner (pixels). The rendered route section runs from the lower left to
# the upper right in every scenario, so this corner is grass.
BOX_X, BOX_Y, BOX_W, BOX_H = 6, 6, 262, 96
PAD = 7
FONT_PX = 13
LINE_PX = 16
GAUGE_X, GAUGE_W, GAUGE_H = 48, 120, 12
"""Gauge bar: left edge and width relative to the box, height (pixels)."""
ROW_CHIP, ROW_GAUGE, ROW_TAU = 2 * LINE_PX + 2, 3 * LINE_PX + 6, 4 * LINE_PX + 6
"""Rows (relative to the box's inner top) of the who-drives chip, the gauge and the tau line."""


class VideoError(Exception):
    """--video cannot be honoured (package missing, folder unusable); the message says what to do."""


def video_format() -> str:
    """"mp4" where imageio and an ffmpeg executable are found, "gif" where only imageio is.

    Raises VideoError (saying what to install) without imageio."""
    try:
        import imageio  # noqa: F401
    except ImportError as e:
        raise VideoError(f"--video needs the imageio package ({e}): {INSTALL}") from e
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as e:
        log.warning("no ffmpeg found (%s): the videos are GIFs; for MP4: %s", e, INSTALL)
        return "gif"
    return "mp4"


def prepare_video_dir(path: Path) -> Path:
    """``path`` as a writable folder (created with its parents if missing), or VideoError saying why not."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise VideoError(f"--video {path} is an existing file, not a folder: give a folder for the videos "
                         "(it is created if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise VideoError(f"--video {path}: cannot create the folder ({e}); give a folder you can write") from e
    if not os.access(path, os.W_OK | os.X_OK):
        raise VideoError(f"--video {path}: the folder is not writable; give a folder you can write")
    return path


def video_name(scenario: str, episode: int, seed: int, fmt: str) -> str:
    """File name of one episode's video, e.g. ``s0__ep000__seed10000.mp4``."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario) or "scenario"
    return f"{safe}__ep{episode:03d}__seed{seed}.{fmt}"


def outcome(info: dict[str, Any]) -> str:
    """How an episode ended, from the env's last info dict."""
    if info.get("collision"):
        return "collision"
    if info.get("off_road"):
        return "off road"
    if info.get("success"):
        return "goal reached"
    if info.get("timeout"):
        return "time out"
    return "stopped"


def gauge_fraction(risk: float, tau: float | None) -> float:
    """Position of ``risk`` on the gauge in [0, 1]: log10 scale over GAUGE_DECADES either side of
    tau (of GAUGE_CENTRE_NO_TAU without one); 0.5 is tau itself; risk <= 0 is 0."""
    if not risk > 0:
        return 0.0
    centre = math.log10(tau if tau is not None and tau > 0 else GAUGE_CENTRE_NO_TAU)
    return min(max((math.log10(risk) - centre + GAUGE_DECADES) / (2 * GAUGE_DECADES), 0.0), 1.0)


@dataclass(frozen=True)
class FrameInfo:
    """What one frame's overlay says."""

    scenario: str
    episode: int
    seed: int
    step: int
    """Env steps taken before this frame's state (0 = after reset)."""
    max_steps: int
    """The episode's step limit."""
    t_s: float
    """Simulated time (s)."""
    speed_mps: float
    """Ego speed (m/s)."""
    source: str | None
    """Who drives the step from this state: "rl", "human" or "fallback"; None on the last frame."""
    risk_name: str | None
    """The risk score's name ("DU", "Var Z"); None: the agent has none (TD3, IARL, the demo's expert)."""
    risk: float | None
    """The score of the action taken from this state; None on the last frame or without a score."""
    tau: float | None
    """tau_risk of Eq. (23) the gauge is centred on; None where unknown."""
    outcome: str | None = None
    """How the episode ended, on its last frame."""


@functools.lru_cache(maxsize=2)
def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)  # Pillow's bundled scalable font (bitmap without FreeType)


def even_size(height: int, width: int) -> tuple[int, int]:
    """Frame size of a video of (height, width) renders: rounded up to even (yuv420p needs it)."""
    return height + height % 2, width + width % 2


def draw_overlay(frame: np.ndarray, info: FrameInfo) -> np.ndarray:
    """A copy of ``frame`` (H, W, 3) uint8, padded to :func:`even_size`, with the info box drawn in
    its top-left corner: scenario, episode, seed; step, time, speed; who drives (or the outcome);
    the risk gauge with its value and tau."""
    from PIL import Image, ImageDraw

    h, w = frame.shape[:2]
    eh, ew = even_size(h, w)
    out = np.pad(frame, ((0, eh - h), (0, ew - w), (0, 0)), mode="edge") if (eh, ew) != (h, w) else frame.copy()
    bh, bw = min(BOX_H, eh - BOX_Y), min(BOX_W, ew - BOX_X)
    if bh <= 0 or bw <= 0:
        return out
    box = out[BOX_Y:BOX_Y + bh, BOX_X:BOX_X + bw]
    box[:] = (box.astype(np.uint16) * 3 // 10 + 14).astype(np.uint8)  # darkened, the road still shows through
    img = Image.fromarray(box)
    d = ImageDraw.Draw(img)
    font = _font(FONT_PX)
    white, grey = (245, 245, 245), (190, 190, 190)
    d.text((PAD, PAD - 2), f"{info.scenario.upper()}   episode {info.episode}   seed {info.seed}", fill=white,
           font=font)
    d.text((PAD, PAD - 2 + LINE_PX), f"step {info.step}/{info.max_steps}   {info.t_s:4.1f} s   "
           f"{info.speed_mps:4.1f} m/s", fill=white, font=font)
    y = PAD + ROW_CHIP
    if info.outcome is not None:
        chip, colour = f"END: {info.outcome}", END_COLOUR
    else:
        chip, colour = f"{(info.source or '?').upper()} drives", SOURCE_COLOURS.get(info.source or "", END_COLOUR)
    cw = int(d.textlength(chip, font=font)) + 12
    d.rectangle((PAD, y, PAD + cw, y + LINE_PX), fill=colour)
    d.text((PAD + 6, y + 1), chip, fill=white, font=font)
    y = PAD + ROW_GAUGE
    if info.risk_name is None:
        d.text((PAD, y - 2), "no DU", fill=grey, font=font)
    else:
        d.text((PAD, y - 2), info.risk_name, fill=white, font=font)
        x0, x1 = PAD + GAUGE_X, PAD + GAUGE_X + GAUGE_W
        d.rectangle((x0 - 1, y - 1, x1, y + GAUGE_H), outline=grey, fill=(35, 35, 35))
        above = info.risk is not None and info.tau is not None and info.risk > info.tau
        if info.risk is not None:
            fill = int(round(gauge_fraction(info.risk, info.tau) * GAUGE_W))
            if fill > 0:
                d.rectangle((x0, y, x0 + fill - 1, y + GAUGE_H - 1), fill=(220, 50, 50) if above else (60, 190, 90))
        if info.tau is not None:
            xt = x0 + GAUGE_W // 2
            d.rectangle((xt - 1, y - 3, xt, y + GAUGE_H + 2), fill=white)
        value = "-" if info.risk is None else f"{info.risk:.3g}"
        d.text((x1 + 6, y - 2), value, fill=white, font=font)
        tau = "tau unknown" if info.tau is None else f"tau {info.tau:.3g}" + ("   over: a gate would hand over" * above)
        d.text((PAD, PAD + ROW_TAU - 2), tau, fill=grey, font=font)
    box[:] = np.asarray(img)
    return out


def gauge_box() -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1) of the gauge bar in a frame (for tests and readers of the video)."""
    r0 = BOX_Y + PAD + ROW_GAUGE
    c0 = BOX_X + PAD + GAUGE_X
    return r0, r0 + GAUGE_H, c0, c0 + GAUGE_W


class EpisodeVideo:
    """One episode's video file, written frame by frame (:meth:`add`), finished by :meth:`close`
    (or the ``with`` block). ``fmt`` from :func:`video_format`; fps = frames per second (the env's
    render_fps, 10 = real time at 0.1 s steps). ``frames``, ``risk_max`` and ``over_tau`` (frames whose
    risk exceeds tau) count what was filmed."""

    def __init__(self, path: Path, fmt: str, fps: float, *, scenario: str, episode: int, seed: int,
                 risk_name: str | None, tau: float | None) -> None:
        if fmt not in ("mp4", "gif"):
            raise ValueError(f"fmt must be 'mp4' or 'gif' (video_format()), got {fmt!r}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        import imageio.v2 as iio
        import imageio.v3 as iio3

        self.path, self.fmt, self.frames = Path(path), fmt, 0
        self.risk_max: float | None = None
        self.over_tau = 0
        self._meta = dict(scenario=scenario, episode=episode, seed=seed, risk_name=risk_name, tau=tau)
        self._duration_ms = 1000.0 / fps
        if fmt == "mp4":
            self._writer = iio.get_writer(self.path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                          quality=MP4_QUALITY, pixelformat="yuv420p", macro_block_size=2,
                                          ffmpeg_log_level="error")
        else:
            self._writer = iio3.imopen(self.path, "w", plugin="pillow")

    def add(self, env, source: str | None, risk: float | None, outcome: str | None = None) -> None:
        """Film the env's current state: ``source`` drives the next step with a risk score ``risk``
        (None: none); on the last frame source and risk are None and ``outcome`` says how it ended."""
        if self._writer is None:
            raise RuntimeError(f"{self.path} is closed; film another episode into a new EpisodeVideo")
        scene = env.unwrapped.scene()
        info = FrameInfo(step=scene.step, max_steps=int(env.unwrapped.max_steps), t_s=scene.t,
                         speed_mps=scene.ego.speed, source=source, risk=risk, outcome=outcome, **self._meta)
        raw = env.render()
        if raw is None:
            raise ValueError("the env renders nothing: make it with render_mode='rgb_array' to film it")
        frame = draw_overlay(raw, info)
        if self.fmt == "mp4":
            self._writer.append_data(frame)
        else:  # Pillow keeps GIF frames until close: quantised to 256 colours as they come (a third of RGB)
            self._writer.write(frame, bits=8, duration=self._duration_ms, loop=0)
        self.frames += 1
        if risk is not None:
            self.risk_max = risk if self.risk_max is None else max(self.risk_max, risk)
            tau = self._meta["tau"]
            self.over_tau += int(tau is not None and risk > tau)

    def close(self) -> Path:
        """Finish the file (again: nothing)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            log.info("wrote %s (%d frames)", self.path, self.frames)
        return self.path

    def __enter__(self) -> EpisodeVideo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
