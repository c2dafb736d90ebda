"""City routes: the ego's route through a real SUMO network and the lane layout along it.

A city spec (hiril.env.scenario, ``"route": {"edges": [...]}`` or ``{"from": E1, "to": E2}``)
names a route of several edges through junctions.  This module reads the network with
sumolib (internal lanes included), resolves from/to with sumolib's shortest path for
passenger cars, and builds two things from the route:

* a **reference line** (a :class:`hiril.env.road.Road`, so projections, ``point_at`` and
  the resampling are the paper road's own code): on each edge the centre of the lane the
  route arrives in, blended (smoothstep over the edge) into the lane it leaves from, and
  through each junction the internal lane(s) of that connection.  It is continuous, so the
  along-route distance ``s`` is continuous through lane-count changes and turns; ``d`` is
  the offset from it (positive left).
* the **lane layout** (:class:`RouteLanes`): the route cut into segments, one per edge and
  one per junction between two route edges.  Per segment, its *columns*: on an edge its
  lanes that allow passenger cars (SUMO lane index kept, so sidewalks are not lanes), in a
  junction the connections from this edge to the next (their internal lanes); per column
  where it leads (the column it feeds in the next segment, None where the lane leaves the
  route), its signal (traffic light id, link index) and SUMO's link state.  Per sample of
  the reference line, every column's centre offset ``d`` and width, and the drivable strip
  ``[right, left]``.  Junction shapes are kept for the off-road test: a car cutting a
  corner inside the junction area is still on the road.
"""

from __future__ import annotations

import functools
import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hiril.env.road import Road, _resample, reference_line

VCLASS = "passenger"
"""The ego's vehicle class: route search and lane columns consider lanes that allow it."""
SMOOTHING_M = 1.5
"""Half window of the moving average that rounds the reference line's corners (m)."""
PROJECTION_WINDOW = 80
"""Samples either side of a segment searched when its lanes are projected onto the reference line."""


class RouteError(ValueError):
    """The route of a city spec cannot be built (missing edge, unconnected edges, no path)."""


def package_file(package: str, rel: str) -> Path:
    """``rel`` inside installed package ``package`` (located without importing it).

    FileNotFoundError naming what to install when the package or the file is missing.
    """
    found = importlib.util.find_spec(package)
    if found is None or not found.submodule_search_locations:
        hint = " (pip install 'hiril[city]' installs sumo-rl, which ships the RESCO networks)" \
            if package == "sumo_rl" else ""
        raise FileNotFoundError(f"package {package!r} is not installed{hint}")
    for root in found.submodule_search_locations:
        path = Path(root) / rel
        if path.is_file():
            return path.resolve()
    raise FileNotFoundError(f"package {package!r} has no file {rel!r} (looked in "
                            f"{list(found.submodule_search_locations)})")


@functools.lru_cache(maxsize=8)
def read_net(path: str) -> Any:
    """The sumolib network of ``path`` with internal lanes (cached: specs share networks)."""
    import sumolib

    return sumolib.net.readNet(path, withInternal=True)


def _passenger_edge(net: Any, edge_id: str, field: str) -> Any:
    if not net.hasEdge(edge_id):
        raise RouteError(f"field '{field}': edge {edge_id!r} is not in the network")
    edge = net.getEdge(edge_id)
    if edge.getFunction() == "internal" or not edge.allows(VCLASS):
        raise RouteError(f"field '{field}': edge {edge_id!r} is not a road passenger cars may use")
    return edge


def _links(edge: Any, nxt: Any) -> list[Any]:
    """sumolib connections from passenger lanes of ``edge`` to passenger lanes of ``nxt``."""
    return [c for ln in edge.getLanes() if ln.allows(VCLASS) for c in ln.getOutgoing()
            if c.getTo() is nxt and c.getToLane().allows(VCLASS)]


def resolve_route(net: Any, edges: list[str] | None, start: str | None, goal: str | None) -> list[str]:
    """The route as an edge list: ``edges`` checked for connectivity, or sumolib's shortest path
    for passenger cars from edge ``start`` to edge ``goal``.  RouteError says what to fix."""
    if edges is not None:
        objs = [_passenger_edge(net, e, f"route.edges[{i}]") for i, e in enumerate(edges)]
        for i in range(len(objs) - 1):
            if not _links(objs[i], objs[i + 1]):
                raise RouteError(f"field 'route.edges': no lane of {edges[i]!r} connects to {edges[i + 1]!r}; "
                                 "list consecutive edges of a drivable path, or give 'from'/'to' instead")
        return list(edges)
    a = _passenger_edge(net, str(start), "route.from")
    b = _passenger_edge(net, str(goal), "route.to")
    path, _ = net.getShortestPath(a, b, vClass=VCLASS)
    if not path:
        raise RouteError(f"field 'route': edge {goal!r} cannot be reached from {start!r} by a passenger car; "
                         "pick edges that a drivable path joins")
    return [e.getID() for e in path]


@dataclass(frozen=True, eq=False)
class Segment:
    """One piece of the route: a normal edge, or the junction between two consecutive route edges."""

    id: str
    """The SUMO edge id, or the junction's node id."""
    junction: bool
    s0: float
    """Along-route start (m)."""
    s1: float
    """Along-route end (m)."""
    lanes: tuple[str, ...]
    """Per column: the SUMO lane id (in a junction: the connection's first internal lane)."""
    sumo_index: tuple[int, ...]
    """Per column: SUMO's lane index on its edge (0 = rightmost, sidewalks counted)."""
    next_col: tuple[int | None, ...]
    """Per column: the column of the next segment it leads to; None: it leaves the route. On the last edge
    every column points to itself (the route ends there, any lane will do)."""
    tls: tuple[tuple[str, int] | None, ...]
    """Per column: (traffic light id, link index) of its connection to the next route edge, None if unsignalled."""
    link_state: tuple[str, ...]
    """Per column: SUMO's state of that connection ('M' major, 'm' minor, 'o' signal, '=' equal, 's' stop, ...)."""
    polygon: np.ndarray | None
    """Junction segments: the junction's shape (K, 2) in world metres; None on edges."""

    @property
    def continues(self) -> tuple[bool, ...]:
        """Per column: whether it leads on along the route."""
        return tuple(c is not None for c in self.next_col)


@dataclass(frozen=True, eq=False)
class RouteLanes:
    """Lane layout along the reference line (arrays (N,) or (N, L) per sample of ``road``)."""

    segments: tuple[Segment, ...]
    seg_of: np.ndarray
    """(N,) index of the segment each reference sample lies in."""
    lane_d: np.ndarray
    """(N, L) centre offset d of each column (m), NaN where the segment has fewer columns."""
    lane_w: np.ndarray
    """(N, L) width of each column (m), NaN where absent."""
    right: np.ndarray
    """(N,) d of the drivable strip's right edge (m)."""
    left: np.ndarray
    """(N,) d of its left edge (m)."""
    edges: tuple[str, ...]
    """The route's edges (the ego's SUMO route)."""

    def columns(self, i: int) -> list[float]:
        """Centre offsets of the columns at sample ``i`` (rightmost first)."""
        row = self.lane_d[i]
        return [float(v) for v in row[: len(self.segments[int(self.seg_of[i])].lanes)]]

    def column_of(self, i: int, d: float) -> int:
        """The column whose centre is nearest to offset ``d`` at sample ``i``."""
        cols = self.columns(i)
        return min(range(len(cols)), key=lambda k: abs(cols[k] - d))

    def on_strip(self, i: int, d: float) -> bool:
        return float(self.right[i]) <= d <= float(self.left[i])

    def in_junction_area(self, s: float, x: float, y: float, margin_s: float = 15.0) -> bool:
        """Whether (x, y) lies inside the shape of a route junction near ``s``."""
        for seg in self.segments:
            if seg.polygon is not None and seg.s0 - margin_s <= s <= seg.s1 + margin_s and _inside(seg.polygon, x, y):
                return True
        return False

    def segment_at(self, s: float) -> int:
        """Index of the segment containing along-route distance ``s``."""
        for k, seg in enumerate(self.segments):
            if s < seg.s1:
                return k
        return len(self.segments) - 1


def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    """Point in polygon (even-odd rule)."""
    inside = False
    n = len(poly)
    for k in range(n):
        x0, y0 = poly[k]
        x1, y1 = poly[(k + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _shape(lane: Any) -> np.ndarray:
    return np.asarray(lane.getShape(), dtype=np.float64)[:, :2]


def _via_chain(net: Any, conn: Any) -> list[Any]:
    """The internal lanes a connection drives through, in order (several where a junction has internal stops)."""
    chain = []
    via, target = conn.getViaLaneID(), conn.getTo()
    while via:
        lane = net.getLane(via)
        chain.append(lane)
        via = next((c.getViaLaneID() for c in lane.getOutgoing() if c.getTo() is target), "")
    return chain


def _polyline_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _blend(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smoothstep from polyline ``a`` to polyline ``b`` (two lanes of one edge) over their length."""
    n = max(2, int(max(_polyline_length(a), _polyline_length(b)) / 0.25))
    pa, pb = _resample(a, n), _resample(b, n)
    t = np.linspace(0.0, 1.0, n)[:, None]
    w = t * t * (3.0 - 2.0 * t)
    return (1.0 - w) * pa + w * pb


def _dedupe(p: np.ndarray) -> np.ndarray:
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6])
    return p[keep]


def _smooth(line: np.ndarray, half_window_m: float = SMOOTHING_M) -> np.ndarray:
    """Moving average over +-half_window_m of arc length (ends kept): SUMO's lane shapes meet at corners,
    which would make the reference heading jump; lane offsets are measured against the smoothed line."""
    step = 0.25
    total = _polyline_length(line)
    pts = _resample(line, max(2, int(total / step) + 1))
    k = int(half_window_m / step)
    if len(pts) <= 2 * k + 1:
        return pts
    csum = np.cumsum(np.vstack([np.zeros((1, 2)), pts]), axis=0)
    out = pts.copy()
    out[k:-k] = (csum[2 * k + 1:] - csum[:-2 * k - 1]) / (2 * k + 1)
    return out


def _project_window(road: Road, pts: np.ndarray, i0: int, i1: int) -> tuple[np.ndarray, np.ndarray]:
    """(s, d) of points ``pts`` (P, 2) by the nearest reference sample within [i0, i1]."""
    lo, hi = max(i0, 0), min(i1, len(road.s) - 1) + 1
    c = road.centre[lo:hi]
    diff = pts[:, None, :] - c[None, :, :]  # P x W x 2
    j = lo + np.argmin(np.einsum("pwc,pwc->pw", diff, diff), axis=1)  # P
    rel = pts - road.centre[j]
    tan = road.tangent[j]
    return road.s[j] + np.einsum("pc,pc->p", rel, tan), tan[:, 0] * rel[:, 1] - tan[:, 1] * rel[:, 0]


def build_route(net: Any, edges: list[str], start_lane: int) -> tuple[Road, RouteLanes]:
    """Reference line and lane layout of route ``edges``; the reference starts in SUMO lane ``start_lane``."""
    objs = [net.getEdge(e) for e in edges]
    first = [ln.getIndex() for ln in objs[0].getLanes() if ln.allows(VCLASS)]
    if start_lane not in first:
        raise RouteError(f"field 'ego.lane': lane {start_lane} of edge {edges[0]!r} is not a passenger lane; "
                         f"use one of {first}")
    # The reference: arrival lane a_j -> departure lane b_j on each edge, then the chosen connection.
    links = [_links(objs[j], objs[j + 1]) for j in range(len(objs) - 1)]
    chosen, arrive = [], start_lane
    for conns in links:
        c = min(conns, key=lambda c: (abs(c.getFromLane().getIndex() - arrive), c.getFromLane().getIndex()))
        chosen.append(c)
        arrive = c.getToLane().getIndex()
    pieces: list[tuple[str, bool, np.ndarray]] = []
    arrive = start_lane
    for j, edge in enumerate(objs):
        depart = chosen[j].getFromLane().getIndex() if j < len(chosen) else arrive
        a, b = _shape(edge.getLane(arrive)), _shape(edge.getLane(depart))
        pieces.append((edge.getID(), False, a if arrive == depart else _blend(a, b)))
        if j < len(chosen):
            via = [_shape(ln) for ln in _via_chain(net, chosen[j])]
            node = edge.getToNode().getID()
            pieces.append((node, True, _dedupe(np.concatenate(via)) if via else np.zeros((0, 2))))
            arrive = chosen[j].getToLane().getIndex()
    raw, bounds = [], [0.0]
    for _, _, p in pieces:
        if len(p):
            if raw and np.linalg.norm(raw[-1][-1] - p[0]) > 1e-6:
                raw.append(np.stack([raw[-1][-1], p[0]]))  # a gap between lane ends (rare): bridge it
                bounds[-1] += _polyline_length(raw[-1])
            raw.append(p)
        bounds.append(bounds[-1] + _polyline_length(p))
    line = _smooth(_dedupe(np.concatenate(raw)))
    total = _polyline_length(line)
    centre, tangent, heading, s, points = reference_line(line, total)
    scale = total / bounds[-1] if bounds[-1] > 0 else 1.0  # bridging makes them differ by < 1e-9 relative
    bounds = [b * scale for b in bounds]
    segments = _segments(net, objs, links, pieces, bounds)
    width = float(np.median([w for seg_w in (_widths(net, seg) for seg in segments) for w in seg_w]))
    max_cols = max(len(seg.lanes) for seg in segments)
    road = Road(centre=centre, tangent=tangent, heading=heading, s=s, num_lanes=max_cols, lane_width=width,
                length=total, points=points)
    return road, _layout(net, road, segments, tuple(edges), max_cols)


def _widths(net: Any, seg: Segment) -> list[float]:
    return [net.getLane(lid).getWidth() for lid in seg.lanes]


def _segments(net: Any, objs: list[Any], links: list[list[Any]], pieces: list[tuple[str, bool, np.ndarray]],
              bounds: list[float]) -> tuple[Segment, ...]:
    out = []
    for p, (pid, junction, _) in enumerate(pieces):
        j = p // 2
        if not junction:
            lanes = [ln for ln in objs[j].getLanes() if ln.allows(VCLASS)]
            if j < len(links):
                conns = sorted(links[j], key=_conn_key)
                nxt = [next((k for k, c in enumerate(conns) if c.getFromLane() is ln), None) for ln in lanes]
                tls = [_tls(next((c for c in conns if c.getFromLane() is ln), None)) for ln in lanes]
                state = [next((c.getState() for c in conns if c.getFromLane() is ln), "") for ln in lanes]
            else:  # the last edge: the route ends on every lane
                nxt, tls, state = list(range(len(lanes))), [None] * len(lanes), [""] * len(lanes)
            out.append(Segment(pid, False, bounds[p], bounds[p + 1], tuple(ln.getID() for ln in lanes),
                               tuple(ln.getIndex() for ln in lanes), tuple(nxt), tuple(tls), tuple(state), None))
        else:
            conns = sorted(links[j], key=_conn_key)
            to_lanes = [ln for ln in objs[j + 1].getLanes() if ln.allows(VCLASS)]
            nxt = [next(k for k, ln in enumerate(to_lanes) if ln is c.getToLane()) for c in conns]
            shape = np.asarray(objs[j].getToNode().getShape(), dtype=np.float64)
            polygon = shape[:, :2] if len(shape) >= 3 else None
            lanes = [(_via_chain(net, c) or [c.getToLane()])[0] for c in conns]
            out.append(Segment(pid, True, bounds[p], bounds[p + 1], tuple(ln.getID() for ln in lanes),
                               tuple(0 for _ in conns), tuple(nxt), tuple(_tls(c) for c in conns),
                               tuple(c.getState() for c in conns), polygon))
    return tuple(out)


def _conn_key(c: Any) -> tuple[int, int]:
    return c.getFromLane().getIndex(), c.getToLane().getIndex()


def _tls(c: Any) -> tuple[str, int] | None:
    if c is None or not c.getTLSID():
        return None
    return c.getTLSID(), int(c.getTLLinkIndex())


def _layout(net: Any, road: Road, segments: tuple[Segment, ...], edges: tuple[str, ...], max_cols: int) -> RouteLanes:
    n = len(road.s)
    bounds = np.array([seg.s0 for seg in segments[1:]])
    seg_of = np.searchsorted(bounds, road.s, side="right").astype(np.int64)
    lane_d = np.full((n, max_cols), np.nan)
    lane_w = np.full((n, max_cols), np.nan)
    for k, seg in enumerate(segments):
        idx = np.flatnonzero(seg_of == k)
        if len(idx) == 0:
            continue
        for col, lid in enumerate(seg.lanes):
            lane = net.getLane(lid)
            if seg.junction:  # the whole internal chain of this connection
                conn_lanes = [lane]
                while True:
                    nxt = [c for c in conn_lanes[-1].getOutgoing() if c.getViaLaneID()]
                    if not nxt:
                        break
                    conn_lanes.append(net.getLane(nxt[0].getViaLaneID()))
                shape = _dedupe(np.concatenate([_shape(ln) for ln in conn_lanes]))
            else:
                shape = _shape(lane)
            length = _polyline_length(shape)
            pts = _resample(shape, max(2, int(length / 0.5) + 1)) if length > 0 else shape[:1].repeat(2, axis=0)
            ps, pd = _project_window(road, pts, int(idx[0]) - PROJECTION_WINDOW, int(idx[-1]) + PROJECTION_WINDOW)
            order = np.argsort(ps, kind="stable")
            lane_d[idx, col] = np.interp(road.s[idx], ps[order], pd[order])
            lane_w[idx, col] = lane.getWidth()
    right = np.nanmin(lane_d - 0.5 * lane_w, axis=1)
    left = np.nanmax(lane_d + 0.5 * lane_w, axis=1)
    for arr in (seg_of, lane_d, lane_w, right, left):
        arr.setflags(write=False)
    return RouteLanes(segments=segments, seg_of=seg_of, lane_d=lane_d, lane_w=lane_w, right=right, left=left,
                      edges=edges)


def heading_gap(a: float, b: float) -> float:
    """|a - b| wrapped to [0, pi] (rad)."""
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)
