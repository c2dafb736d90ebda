"""Static world-frame rasters of the road, built once per env and sampled by BEV and render.

Three layers on a grid of ``resolution`` metres per cell covering the road plus a margin:
``drivable`` (1 on the road), ``markings`` (1 on lane lines and road edges) and ``s``
(along-route distance of the cell, for the goal region).  Row 0 is the *lowest* y.
Built by splatting a dense (s, d) sampling of the road, so no per-cell projection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiril.env.road import Road

MARKING_HALF_WIDTH_M = 0.15


@dataclass(frozen=True, eq=False)
class RoadRaster:
    """World rasters (row = y, column = x) with a one-cell zero border."""

    x0: float
    """World x of column 0's left edge (m)."""
    y0: float
    """World y of row 0's lower edge (m)."""
    resolution: float
    """Metres per cell."""
    drivable: np.ndarray
    """(R, C) float32 in {0, 1}."""
    markings: np.ndarray
    """(R, C) float32 in {0, 1}."""
    s: np.ndarray
    """(R, C) float32 along-route distance (m); -1 off the road."""

    @property
    def shape(self) -> tuple[int, int]:
        return self.drivable.shape  # type: ignore[return-value]

    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row/column indices of world points, clamped onto the zero border."""
        rows, cols = self.drivable.shape
        r = np.clip(((y - self.y0) / self.resolution).astype(np.int64), 0, rows - 1)
        c = np.clip(((x - self.x0) / self.resolution).astype(np.int64), 0, cols - 1)
        return r, c


def _splat(road: Road, s: np.ndarray, d: np.ndarray, x0: float, y0: float, res: float,
           shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells hit by route points (s, d) (flattened meshgrid) -> (rows, cols, s)."""
    i = np.clip(np.rint(s / road.s[1]).astype(np.int64), 0, len(road.s) - 1)
    t = road.tangent[i]
    ds = s - road.s[i]
    x = road.centre[i, 0] + ds * t[:, 0] - d * t[:, 1]
    y = road.centre[i, 1] + ds * t[:, 1] + d * t[:, 0]
    r = ((y - y0) / res).astype(np.int64)
    c = ((x - x0) / res).astype(np.int64)
    ok = (r >= 1) & (r < shape[0] - 1) & (c >= 1) & (c < shape[1] - 1)
    return r[ok], c[ok], s[ok]


def build_raster(road: Road, resolution: float = 0.25, margin_m: float = 30.0) -> RoadRaster:
    """Rasterise ``road`` at ``resolution`` m/cell with ``margin_m`` of empty space around it."""
    hw = road.half_width
    lo = road.centre.min(axis=0) - hw - margin_m
    hi = road.centre.max(axis=0) + hw + margin_m
    shape = (int((hi[1] - lo[1]) / resolution) + 2, int((hi[0] - lo[0]) / resolution) + 2)
    x0, y0 = float(lo[0]), float(lo[1])
    step = 0.4 * resolution
    s_grid = np.arange(0.0, road.length, step)
    drivable = np.zeros(shape, np.float32)
    markings = np.zeros(shape, np.float32)
    s_map = np.full(shape, -1.0, np.float32)
    d_road = np.arange(-hw, hw + 1e-9, step)
    ss, dd = np.meshgrid(s_grid, d_road, indexing="ij")
    r, c, sv = _splat(road, ss.ravel(), dd.ravel(), x0, y0, resolution, shape)
    drivable[r, c] = 1.0
    s_map[r, c] = sv
    lines = np.array([-hw + k * road.lane_width for k in range(road.num_lanes + 1)])
    d_mark = (lines[:, None] + np.arange(-MARKING_HALF_WIDTH_M, MARKING_HALF_WIDTH_M + 1e-9, step)[None, :]).ravel()
    ss, dd = np.meshgrid(s_grid, d_mark, indexing="ij")
    r, c, _ = _splat(road, ss.ravel(), dd.ravel(), x0, y0, resolution, shape)
    markings[r, c] = 1.0
    for arr in (drivable, markings, s_map):
        arr.setflags(write=False)
    return RoadRaster(x0=x0, y0=y0, resolution=resolution, drivable=drivable, markings=markings, s=s_map)
