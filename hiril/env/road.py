"""Road geometry of a route: centre line, lanes, edges, and projections onto it.

Read once per env from the SUMO files (plain XML, no libsumo); everything here is pure
numpy.  Frame conventions: world x/y in metres (SUMO's), heading in radians counter-
clockwise from +x; along-route distance ``s`` (m) from the route start; lateral offset
``d`` (m) from the road centre line, positive to the left.  SUMO's lane index 0 is the
rightmost lane, so lane i's centre lies at ``d = (i - (n - 1) / 2) * lane_width``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SAMPLE_SPACING_M = 0.5
"""Spacing of the resampled centre line (m); projections are exact to well below 1 cm."""


@dataclass(frozen=True)
class VehicleType:
    """Size and class of a SUMO vType (from the additional file)."""

    id: str
    vclass: str
    length: float
    width: float
    max_speed: float


@dataclass(frozen=True, eq=False)
class Road:
    """Resampled geometry of a route (arrays are read-only)."""

    centre: np.ndarray
    """(N, 2) centre-line points, SAMPLE_SPACING_M apart."""
    tangent: np.ndarray
    """(N, 2) unit tangents at the centre-line points."""
    heading: np.ndarray
    """(N,) tangent heading (rad)."""
    s: np.ndarray
    """(N,) along-route distance of each point (m)."""
    num_lanes: int
    lane_width: float
    """Width of each lane (m)."""
    length: float
    """Route length (m)."""
    points: list[tuple[float, float, float, float]] = field(default_factory=list, repr=False)
    """(x, y, tx, ty) per sample as Python floats, for the per-step scalar projection."""

    @property
    def half_width(self) -> float:
        """Half the drivable road width (m)."""
        return 0.5 * self.num_lanes * self.lane_width

    def lane_offset(self, lane: int) -> float:
        """Lateral offset d of lane ``lane``'s centre (m)."""
        return (lane - 0.5 * (self.num_lanes - 1)) * self.lane_width

    def lane_of(self, d: float) -> int:
        """Lane index that contains lateral offset ``d`` (clamped to the road's lanes)."""
        idx = int(math.floor((d + self.half_width) / self.lane_width))
        return min(max(idx, 0), self.num_lanes - 1)

    def polyline(self, d: float, s_lo: float = 0.0, s_hi: float | None = None) -> np.ndarray:
        """(M, 2) points of the curve at constant offset ``d`` between ``s_lo`` and ``s_hi``."""
        s_hi = self.length if s_hi is None else s_hi
        mask = (self.s >= s_lo) & (self.s <= s_hi)
        normal = np.stack([-self.tangent[mask, 1], self.tangent[mask, 0]], axis=1)
        return self.centre[mask] + d * normal

    def point_at(self, s: float, d: float = 0.0) -> tuple[float, float, float]:
        """World (x, y, heading) of route coordinate (s, d)."""
        i = int(np.clip(round(s / self.s[1]), 0, len(self.s) - 1))
        tx, ty = self.tangent[i]
        ds = s - self.s[i]
        x = self.centre[i, 0] + ds * tx - d * ty
        y = self.centre[i, 1] + ds * ty + d * tx
        return float(x), float(y), float(self.heading[i])

    def project(self, x: float, y: float, hint: int = -1) -> tuple[float, float, int]:
        """Route coordinates (s, d) of one point and the nearest sample index.

        With ``hint`` >= 0 (last step's index) the nearest sample is found by walking
        from it downhill in distance (the ego moves < 2 m per step, so a few samples);
        otherwise by a vectorised search over all samples.
        """
        pts = self.points
        if hint < 0 or not pts:
            dx = x - self.centre[:, 0]
            dy = y - self.centre[:, 1]
            i = int(np.argmin(dx * dx + dy * dy))
        else:
            i, last = hint, len(pts) - 1
            px, py, _, _ = pts[i]
            best = (x - px) ** 2 + (y - py) ** 2
            for direction in (1, -1):
                while 0 <= i + direction <= last:
                    qx, qy, _, _ = pts[i + direction]
                    dist = (x - qx) ** 2 + (y - qy) ** 2
                    if dist >= best:
                        break
                    i, best = i + direction, dist
        px, py, tx, ty = pts[i] if pts else (*self.centre[i], *self.tangent[i])
        dx, dy = x - px, y - py
        return float(self.s[i]) + dx * tx + dy * ty, tx * dy - ty * dx, i

    def project_many(self, xy: np.ndarray, stride: int = 16) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised route coordinates of points ``xy`` (K, 2) -> (s (K,), d (K,)).

        Coarse nearest sample over every ``stride``-th point, then exact within +-stride of it
        (the road's curvature radius is far larger than stride * spacing).
        """
        if len(xy) == 0:
            return np.zeros(0), np.zeros(0)
        n = len(self.s)
        coarse = self.centre[::stride]  # M x 2
        diff = xy[:, None, :] - coarse[None, :, :]  # K x M x 2
        j = np.argmin(np.einsum("kmc,kmc->km", diff, diff), axis=1) * stride  # K
        window = np.clip(j[:, None] + np.arange(-stride, stride + 1)[None, :], 0, n - 1)  # K x (2 stride + 1)
        diff = xy[:, None, :] - self.centre[window]  # K x W x 2
        idx = window[np.arange(len(xy)), np.argmin(np.einsum("kwc,kwc->kw", diff, diff), axis=1)]  # K
        rel = xy - self.centre[idx]  # K x 2
        tan = self.tangent[idx]  # K x 2
        s = self.s[idx] + np.einsum("kc,kc->k", rel, tan)
        d = tan[:, 0] * rel[:, 1] - tan[:, 1] * rel[:, 0]
        return s, d


def _parse_shape(text: str) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")[:2]] for p in text.split()], dtype=np.float64)


def reference_line(raw: np.ndarray, total: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                             list[tuple[float, ...]]]:
    """A route's reference line from its raw polyline ``raw`` [P, 2] of length ``total``: the centre
    resampled every SAMPLE_SPACING_M, unit tangents, headings, arc lengths s (all read-only) and the
    (x, y, tx, ty) points. Resampling makes the spacing exactly total / (n - 1), so s is derived."""
    n = int(total / SAMPLE_SPACING_M) + 1
    centre = _resample(raw, n)
    s = np.linspace(0.0, total, n)
    grad = np.gradient(centre, axis=0)
    tangent = grad / np.linalg.norm(grad, axis=1, keepdims=True)
    heading = np.arctan2(tangent[:, 1], tangent[:, 0])
    for arr in (centre, tangent, heading, s):
        arr.setflags(write=False)
    points = [tuple(p) for p in np.concatenate([centre, tangent], axis=1).tolist()]
    return centre, tangent, heading, s, points


def _resample(shape: np.ndarray, num: int) -> np.ndarray:
    """``num`` points spread evenly by arc length along polyline ``shape`` (M, 2)."""
    seg = np.linalg.norm(np.diff(shape, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, cum[-1], num)
    return np.stack([np.interp(t, cum, shape[:, 0]), np.interp(t, cum, shape[:, 1])], axis=1)


def load_road(network: Path, route_edges: list[str]) -> Road:
    """Centre line and lane layout of ``route_edges`` in SUMO network ``network``."""
    root = ET.parse(network).getroot()
    edges = {e.get("id"): e for e in root.iter("edge") if e.get("function") != "internal"}
    pieces: list[np.ndarray] = []
    num_lanes = lane_width = None
    for edge_id in route_edges:
        if edge_id not in edges:
            raise ValueError(f"{network}: route edge {edge_id!r} is not in the network")
        lanes = sorted(edges[edge_id].iter("lane"), key=lambda ln: int(ln.get("index")))
        widths = {float(ln.get("width", "3.2")) for ln in lanes}
        if num_lanes not in (None, len(lanes)) or len(widths) != 1:
            raise ValueError(f"{network}: route edges must all have the same lane count and lane width")
        num_lanes, lane_width = len(lanes), widths.pop()
        shapes = [_parse_shape(ln.get("shape")) for ln in lanes]
        length = max(float(np.linalg.norm(np.diff(sh, axis=0), axis=1).sum()) for sh in shapes)
        num = max(2, int(length / 0.25))
        pieces.append(np.mean([_resample(sh, num) for sh in shapes], axis=0))
    assert num_lanes is not None and lane_width is not None
    raw = np.concatenate(pieces)
    seg = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    total = float(seg.sum())
    centre, tangent, heading, s, points = reference_line(raw, total)
    return Road(centre=centre, tangent=tangent, heading=heading, s=s, num_lanes=num_lanes,
                lane_width=lane_width, length=total, points=points)


def load_additional(additional: Path) -> tuple[dict[str, VehicleType], dict[str, list[str]]]:
    """vTypes and routes (id -> edge list) declared in a SUMO additional file."""
    root = ET.parse(additional).getroot()
    vtypes = {}
    for vt in root.iter("vType"):
        vid = vt.get("id")
        vtypes[vid] = VehicleType(id=vid, vclass=vt.get("vClass", "passenger"),
                                  length=float(vt.get("length", "5.0")), width=float(vt.get("width", "1.8")),
                                  max_speed=float(vt.get("maxSpeed", "55.55")))
    routes = {r.get("id"): r.get("edges", "").split() for r in root.iter("route")}
    return vtypes, routes
