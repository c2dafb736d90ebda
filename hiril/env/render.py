"""render_mode "rgb_array": a fixed top-down view of the route section the episode uses.

The background (grass, asphalt, lane lines, goal line) is built once from the
RoadRaster; vehicles are drawn as filled oriented boxes each frame.  North (+y) is up.
"""

from __future__ import annotations

import math

import numpy as np

from hiril.env.raster import RoadRaster
from hiril.env.road import Road

GRASS = (86, 125, 70)
ASPHALT = (70, 70, 74)
MARKING = (235, 235, 235)
GOAL = (220, 40, 40)
JUNCTION = (92, 92, 98)
SIGNAL_COLOURS = {1: (40, 200, 60), 2: (250, 200, 30), 3: (230, 30, 30)}
"""Stop-line colours by signal code (hiril.env.city_raster.signal_code): green, yellow, red."""
EGO_COLOUR = (0, 150, 255)
VCLASS_COLOURS = {"passenger": (225, 225, 225), "truck": (235, 150, 40), "bus": (240, 215, 50),
                  "motorcycle": (205, 70, 205)}


class TopDownRenderer:
    """Draws the road section s in [s_lo, s_hi] and the vehicles on it as an (H, W, 3) uint8 image."""

    def __init__(self, road: Road, raster: RoadRaster, s_lo: float, s_hi: float, goal_s: float,
                 margin_m: float = 6.0) -> None:
        self.raster = raster
        pts = road.polyline(0.0, s_lo, s_hi)
        hw = road.half_width + margin_m
        lo, hi = pts.min(axis=0) - hw, pts.max(axis=0) + hw
        res = raster.resolution
        rows, cols = raster.drivable.shape
        self.r0 = max(int((lo[1] - raster.y0) / res), 0)  # clamped: a wide margin stays inside the raster
        self.r1 = min(int((hi[1] - raster.y0) / res), rows)
        self.c0 = max(int((lo[0] - raster.x0) / res), 0)
        self.c1 = min(int((hi[0] - raster.x0) / res), cols)
        drv = raster.drivable[self.r0:self.r1, self.c0:self.c1] > 0
        mrk = raster.markings[self.r0:self.r1, self.c0:self.c1] > 0
        s_map = raster.s[self.r0:self.r1, self.c0:self.c1]
        img = np.empty(drv.shape + (3,), np.uint8)
        img[:] = GRASS
        img[drv] = ASPHALT
        junction = getattr(raster, "junction", None)  # city rasters (hiril.env.city_raster)
        if junction is not None:
            img[junction[self.r0:self.r1, self.c0:self.c1] > 0] = JUNCTION
        img[mrk] = MARKING
        img[drv & (np.abs(s_map - goal_s) < max(0.4, 0.6 * res))] = GOAL
        self.background = img
        rows, cols = np.meshgrid(np.arange(img.shape[0]), np.arange(img.shape[1]), indexing="ij")
        self.wx = raster.x0 + (cols + self.c0 + 0.5) * res  # world x of each pixel centre
        self.wy = raster.y0 + (rows + self.r0 + 0.5) * res

    def draw(self, boxes: list[tuple[float, float, float, float, float, tuple[int, int, int]]],
             signals: dict[tuple[str, int], str] | None = None) -> np.ndarray:
        """Image with ``boxes`` = [(x, y, heading, length, width, rgb), ...] drawn; row 0 is the top (north).

        ``signals`` (city rasters): (tls, link) -> SUMO state; each stop line is painted in its signal's colour."""
        img = self.background.copy()
        if signals is not None:
            from hiril.env.city_raster import signal_code

            cols_total = self.raster.drivable.shape[1]
            for tls, link, cells in getattr(self.raster, "stop_lines", ()):
                colour = SIGNAL_COLOURS.get(signal_code(signals.get((tls, link))))
                if colour is None:
                    continue
                r, c = cells // cols_total - self.r0, cells % cols_total - self.c0
                ok = (r >= 0) & (r < img.shape[0]) & (c >= 0) & (c < img.shape[1])
                img[r[ok], c[ok]] = colour
        res = self.raster.resolution
        for x, y, heading, length, width, colour in boxes:
            ext = 0.5 * math.hypot(length, width)
            r0 = max(int((y - ext - self.raster.y0) / res) - self.r0, 0)
            r1 = min(int((y + ext - self.raster.y0) / res) - self.r0 + 1, img.shape[0])
            c0 = max(int((x - ext - self.raster.x0) / res) - self.c0, 0)
            c1 = min(int((x + ext - self.raster.x0) / res) - self.c0 + 1, img.shape[1])
            if r0 >= r1 or c0 >= c1:
                continue
            dx = self.wx[r0:r1, c0:c1] - x
            dy = self.wy[r0:r1, c0:c1] - y
            ch, sh = math.cos(heading), math.sin(heading)
            inside = (np.abs(ch * dx + sh * dy) <= 0.5 * length) & (np.abs(-sh * dx + ch * dy) <= 0.5 * width)
            img[r0:r1, c0:c1][inside] = colour
        return np.ascontiguousarray(img[::-1])

    def mark_points(self, img: np.ndarray, points: list[tuple[float, float]],
                    colour: tuple[int, int, int] = (120, 200, 255)) -> np.ndarray:
        """Copy of a drawn image with 3x3-pixel dots at world points (x, y), e.g. a driven path."""
        out = img.copy()
        res = self.raster.resolution
        for x, y in points:
            col = int((x - self.raster.x0) / res) - self.c0
            row = out.shape[0] - 1 - (int((y - self.raster.y0) / res) - self.r0)  # image is north-up
            if 1 <= row < out.shape[0] - 1 and 1 <= col < out.shape[1] - 1:
                out[row - 1:row + 2, col - 1:col + 2] = colour
        return out
