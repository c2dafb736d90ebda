"""World rasters and the BEV of a city route: the network's roads and junctions around the route,
the route's lane lines, and its signals' stop lines coloured by state.

:class:`CityRaster` is a RoadRaster (``drivable``: every passenger lane and junction of the network
within ``margin_m`` of the route; ``markings``: the route's lane lines, not drawn inside junctions;
``s``: along-route distance on the route's own strip) plus ``junction`` (1 inside a junction's
shape) and the cells of each signalled stop line on the route.  The city BEV ("city-v1",
:class:`CityBevRasteriser`) has 6 channels (6, H, W): 0-3 as the paper's BEV (drivable, lane lines,
beyond the goal, vehicles), 4 junction areas, 5 the route's stop lines by signal state (red 1.0,
yellow 0.66, green 0.33, 0 where no signal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiril.env.city import RED, YELLOW, CityRoute
from hiril.env.network import VCLASS, read_net
from hiril.env.observation import BevRasteriser, Traffic
from hiril.env.raster import MARKING_HALF_WIDTH_M, RoadRaster, _splat

CITY_BEV_CHANNELS = 6
CITY_RASTER_RESOLUTION = 0.5
"""Metres per cell of the city world raster (the BEV samples it at 0.75 m per pixel)."""
SIGNAL_CODES = {"red": 3, "yellow": 2, "green": 1}
SIGNAL_VALUES = np.array([0.0, 0.33, 0.66, 1.0], np.float32)


@dataclass(frozen=True, eq=False)
class CityRaster(RoadRaster):
    junction: np.ndarray = field(default_factory=lambda: np.zeros((1, 1), np.float32))
    """(R, C) float32 in {0, 1}: inside a junction's shape."""
    stop_lines: tuple[tuple[str, int, np.ndarray], ...] = ()
    """(tls id, link index, flat cell indices) of each signalled stop line on the route."""


def signal_code(state: str | None) -> int:
    """0 none, 1 green, 2 yellow, 3 red (SIGNAL_CODES) of one SUMO signal character."""
    if state is None or state in "oO":
        return 0
    if state in RED:
        return 3
    return 2 if state in YELLOW else 1


def _fill_polygon(mask: np.ndarray, poly: np.ndarray, x0: float, y0: float, res: float) -> None:
    from matplotlib.path import Path as MplPath

    lo = np.floor((poly.min(axis=0) - [x0, y0]) / res).astype(int)
    hi = np.ceil((poly.max(axis=0) - [x0, y0]) / res).astype(int)
    lo = np.clip(lo, 0, [mask.shape[1] - 1, mask.shape[0] - 1])
    hi = np.clip(hi, 0, [mask.shape[1] - 1, mask.shape[0] - 1])
    if (hi <= lo).any():
        return
    cols, rows = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    pts = np.stack([x0 + (cols.ravel() + 0.5) * res, y0 + (rows.ravel() + 0.5) * res], axis=1)
    inside = MplPath(poly).contains_points(pts)
    mask[rows.ravel()[inside], cols.ravel()[inside]] = 1.0


def _splat_lane(mask: np.ndarray, shape: np.ndarray, width: float, x0: float, y0: float, res: float) -> None:
    step = 0.4 * res
    for a, b in zip(shape[:-1], shape[1:]):
        seg = b - a
        length = float(np.hypot(*seg))
        if length < 1e-6:
            continue
        t = seg / length
        nrm = np.array([-t[1], t[0]])
        along = np.arange(0.0, length + 1e-9, step)
        across = np.arange(-0.5 * width, 0.5 * width + 1e-9, step)
        pts = a[None, None, :] + along[:, None, None] * t + across[None, :, None] * nrm
        r = ((pts[..., 1] - y0) / res).astype(np.int64).ravel()
        c = ((pts[..., 0] - x0) / res).astype(np.int64).ravel()
        ok = (r >= 1) & (r < mask.shape[0] - 1) & (c >= 1) & (c < mask.shape[1] - 1)
        mask[r[ok], c[ok]] = 1.0


def build_city_raster(route: CityRoute, network: Path, margin_m: float = 40.0,
                      resolution: float = CITY_RASTER_RESOLUTION) -> CityRaster:
    """Rasterise the network around ``route`` (module docstring)."""
    road, lanes = route.road, route.lanes
    lo = road.centre.min(axis=0) - margin_m
    hi = road.centre.max(axis=0) + margin_m
    shape = (int((hi[1] - lo[1]) / resolution) + 2, int((hi[0] - lo[0]) / resolution) + 2)
    x0, y0 = float(lo[0]), float(lo[1])
    drivable = np.zeros(shape, np.float32)
    junction = np.zeros(shape, np.float32)
    net = read_net(str(network))

    def near(poly: np.ndarray) -> bool:
        return bool(((poly >= lo) & (poly <= hi)).all(axis=1).any())

    for edge in net.getEdges(withInternal=True):
        for ln in edge.getLanes():
            pts = np.asarray(ln.getShape(), dtype=np.float64)[:, :2]
            if ln.allows(VCLASS) and near(pts):
                _splat_lane(drivable, pts, ln.getWidth(), x0, y0, resolution)
    for node in net.getNodes():
        poly = np.asarray(node.getShape(), dtype=np.float64)
        if len(poly) >= 3 and near(poly[:, :2]):
            _fill_polygon(junction, poly[:, :2], x0, y0, resolution)
    np.maximum(drivable, junction, out=drivable)
    # the route's own strip (s map) and lane lines
    step = 0.4 * resolution
    s_grid = np.arange(0.0, road.length, step)
    idx = np.clip(np.rint(s_grid / route.spacing).astype(np.int64), 0, len(road.s) - 1)
    s_map = np.full(shape, -1.0, np.float32)
    markings = np.zeros(shape, np.float32)
    frac = np.arange(0.0, 1.0 + 1e-9, 0.05)
    right, left = lanes.right[idx], lanes.left[idx]
    ss = np.repeat(s_grid, len(frac))
    dd = (right[:, None] + (left - right)[:, None] * frac[None, :]).ravel()
    r, c, sv = _splat(road, ss, dd, x0, y0, resolution, shape)
    s_map[r, c] = sv
    drivable[r, c] = 1.0
    on_edge = np.array([not lanes.segments[int(k)].junction for k in lanes.seg_of[idx]])
    offs = np.arange(-MARKING_HALF_WIDTH_M, MARKING_HALF_WIDTH_M + 1e-9, step)
    bounds = np.concatenate([lanes.lane_d[idx] - 0.5 * lanes.lane_w[idx], lanes.lane_d[idx] + 0.5 * lanes.lane_w[idx]],
                            axis=1)  # samples x 2L
    for col in range(bounds.shape[1]):
        ok = on_edge & ~np.isnan(bounds[:, col])
        ss = np.repeat(s_grid[ok], len(offs))
        dd = (bounds[ok, col][:, None] + offs[None, :]).ravel()
        r, c, _ = _splat(road, ss, dd, x0, y0, resolution, shape)
        markings[r, c] = 1.0
    stops = []
    for seg in lanes.segments:
        if seg.junction:
            continue
        for col, tls in enumerate(seg.tls):
            if tls is None:
                continue
            ss_line = np.arange(max(seg.s1 - 1.0, seg.s0), seg.s1, step)
            i = route.index(seg.s1 - 0.25)
            d_mid, w = float(lanes.lane_d[i, col]), float(lanes.lane_w[i, col])
            across = np.arange(d_mid - 0.5 * w, d_mid + 0.5 * w + 1e-9, step)
            ss, dd = np.meshgrid(ss_line, across, indexing="ij")
            r, c, _ = _splat(road, ss.ravel(), dd.ravel(), x0, y0, resolution, shape)
            stops.append((tls[0], tls[1], np.unique(r * shape[1] + c)))
    for arr in (drivable, markings, s_map, junction):
        arr.setflags(write=False)
    return CityRaster(x0=x0, y0=y0, resolution=resolution, drivable=drivable, markings=markings, s=s_map,
                      junction=junction, stop_lines=tuple(stops))


class CityBevRasteriser(BevRasteriser):
    """The paper's BEV plus junction areas and signal states (CITY_BEV_CHANNELS channels)."""

    def __init__(self, raster: CityRaster, *args: float) -> None:
        super().__init__(raster, *args)  # type: ignore[arg-type]
        self._packed_base = self._packed_base | ((raster.junction > 0).astype(np.uint8) << 3)
        self._packed = self._packed_base
        self._signals = np.zeros(raster.drivable.size, np.uint8)

    @property
    def shape(self) -> tuple[int, int, int]:
        return CITY_BEV_CHANNELS, self.size, self.size

    def set_signals(self, states: dict[tuple[str, int], str]) -> None:
        """Colour the stop lines by the signals' current characters ((tls, link) -> SUMO state)."""
        for tls, link, cells in self.raster.stop_lines:  # type: ignore[attr-defined]
            self._signals[cells] = signal_code(states.get((tls, link)))

    def city(self, ego_x: float, ego_y: float, ego_heading: float, ego_speed: float, goal_s: float,
             traffic: Traffic, states: dict[tuple[str, int], str]) -> np.ndarray:
        """The city BEV (6, H, W) float32."""
        self.set_signals(states)
        n = self.size
        c, s = math.cos(ego_heading), math.sin(ego_heading)
        packed, ri = self._cells(ego_x, ego_y, c, s, goal_s)
        out = np.empty((CITY_BEV_CHANNELS, n, n), np.float32)
        codes = packed.ravel()[ri]
        flat = out.reshape(CITY_BEV_CHANNELS, -1)
        np.bitwise_and(codes, 1, out=flat[0], casting="unsafe")
        np.bitwise_and(codes >> 1, 1, out=flat[1], casting="unsafe")
        np.bitwise_and(codes >> 2, 1, out=flat[2], casting="unsafe")
        np.bitwise_and(codes >> 3, 1, out=flat[4], casting="unsafe")
        flat[5] = SIGNAL_VALUES[self._signals[ri]]
        self._vehicles(out[3], ego_x, ego_y, ego_speed, c, s, traffic)
        return out
