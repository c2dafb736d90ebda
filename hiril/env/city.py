"""What the ego knows on a city route each step, and the city observation ("city-v1").

:class:`CityRoute` bundles the reference line (a Road) and the lane layout (hiril.env.network)
and answers the questions the env, the observation and the expert ask: which lane the ego
is in, where that lane leads (:meth:`CityRoute.path_d`: the offset of a lane followed through
the junctions ahead), the next signal and junction.

Kinematic observation "city-v1" (float32 (94,), clipped to [-5, 5]), only for city specs:

    [0:12]  the paper's 12 ego/road features, measured against the local lanes: [2] offset from
            the current lane's centre / half its width, [3] offset from the drivable strip's
            centre / half the strip's width, [9] [10] distances to the strip's left / right edge
            / half its width; [5] remaining goal distance / goal distance
    [12:66] 6 vehicle blocks by lane role (leader / follower in the ego's lane, left, right), as
            the paper's "lanes" slots, lanes taken along the route: a vehicle counts when it is on
            the route's strip and heads along it (within 45 deg); its lane relative to the ego is
            where the ego's lane leads at the vehicle's s
    [84:94] city features: next signal within 150 m: present, distance to its stop line / 100,
            red, yellow, green (one-hot); distance to the next junction / 100 (0 inside one);
            in a junction; distance to the end of the current lane / 100; whether the ego's lane
            continues on the route; direction to the nearest lane that does ((col - own) / 2, left +)
    [66:84] 2 vehicle blocks: the nearest vehicles that are not along the route (crossing,
            oncoming), by gap, same 9 features

Distances beyond 150 m read 1.5.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hiril.env.network import RouteLanes, heading_gap
from hiril.env.observation import _ROLE_BASE, EGO_FEATURES, LANE_ROLES, VEHICLE_FEATURES, Traffic
from hiril.env.road import Road
from hiril.env.scene import RoadInfo

CITY_FEATURES = 10
EXTRA_BLOCKS = 2
CITY_OBS_SIZE = EGO_FEATURES + VEHICLE_FEATURES * (len(LANE_ROLES) + EXTRA_BLOCKS) + CITY_FEATURES
LOOK_M = 150.0
"""How far ahead the observation looks for signals and junctions (m)."""
ALIGNED_RAD = math.radians(45.0)
"""A vehicle within this heading of the route at its s drives along it."""
RED, YELLOW, GREEN = "rRu", "yY", "gGs"
"""SUMO signal characters by meaning ('u' red-yellow counts as red, 's' green right-turn arrow as green)."""


@dataclass(frozen=True)
class Signal:
    """The next traffic light on the ego's lane path."""

    tls: str
    link: int
    stop_s: float
    """Along-route distance of its stop line (the end of the edge before the junction, m)."""
    segment: int
    """The junction segment it guards."""


class CityRoute:
    """Reference line + lane layout of a city route (see the module docstring)."""

    def __init__(self, road: Road, lanes: RouteLanes) -> None:
        self.road, self.lanes = road, lanes
        self.segments = lanes.segments
        self.spacing = float(road.s[1])

    def index(self, s: float) -> int:
        return min(max(int(round(s / self.spacing)), 0), len(self.road.s) - 1)

    def column(self, s: float, d: float) -> tuple[int, int]:
        """(segment, column) of route coordinate (s, d)."""
        i = self.index(s)
        return int(self.lanes.seg_of[i]), self.lanes.column_of(i, d)

    def lane_width(self, s: float, col: int) -> float:
        w = float(self.lanes.lane_w[self.index(s), col])
        return w if w == w else self.road.lane_width

    def continuing(self, k: int, col: int) -> int:
        """The column of segment ``k`` nearest to ``col`` that leads on along the route."""
        cont = self.segments[k].continues
        cands = [c for c in range(len(cont)) if cont[c]]
        if not cands:
            return col
        return min(cands, key=lambda c: (abs(c - col), c))

    def path(self, k: int, col: int, s_hi: float) -> list[tuple[int, int]]:
        """(segment, column) pairs from (k, col) on to s_hi: each lane followed into the one it leads to;
        a lane that leaves the route is swapped for the nearest one that stays (where the driver must go)."""
        out = [(k, col)]
        while self.segments[k].s1 < s_hi and k + 1 < len(self.segments):
            nxt = self.segments[k].next_col[col]
            if nxt is None:
                col = self.continuing(k, col)
                out[-1] = (k, col)
                nxt = self.segments[k].next_col[col]
                if nxt is None:
                    break
            k, col = k + 1, nxt
            out.append((k, col))
        return out

    def path_d(self, k: int, col: int, s: float) -> float:
        """Offset d at along-route distance ``s`` of the lane (k, col) followed forward (or, behind, its own)."""
        seg_path = self.path(k, col, s) if s >= self.segments[k].s0 else [(k, col)]
        kk, cc = seg_path[-1]
        for seg_k, seg_c in seg_path:
            if self.segments[seg_k].s0 <= s < self.segments[seg_k].s1:
                kk, cc = seg_k, seg_c
                break
        i = self.index(s)
        i = min(max(i, int(np.searchsorted(self.lanes.seg_of, kk, "left"))),
                int(np.searchsorted(self.lanes.seg_of, kk, "right")) - 1)
        v = float(self.lanes.lane_d[i, cc])
        return v if v == v else 0.0

    def next_signal(self, s: float, k: int, col: int) -> Signal | None:
        """The first signal ahead of ``s`` on the lane path of (k, col), within LOOK_M."""
        for seg_k, seg_c in self.path(k, col, s + LOOK_M):
            seg = self.segments[seg_k]
            if seg.junction or seg.s1 < s or seg.s1 > s + LOOK_M:
                continue
            tls = seg.tls[seg_c] if seg.continues[seg_c] else seg.tls[self.continuing(seg_k, seg_c)]
            if tls is not None:
                return Signal(tls[0], tls[1], seg.s1, seg_k + 1)
        return None

    def next_junction(self, s: float, k: int) -> tuple[float, bool]:
        """(distance to the next junction's start (0 inside one), inside a junction)."""
        if self.segments[k].junction:
            return 0.0, True
        for seg in self.segments[k + 1:]:
            if seg.junction and seg.s1 > seg.s0:
                return seg.s0 - s, False
        return math.inf, False


def signal_flags(state: str) -> tuple[float, float, float]:
    """(red, yellow, green) of one SUMO signal character."""
    return float(state in RED), float(state in YELLOW), float(state in GREEN)


def _block(out: np.ndarray, o: int, fwd: float, left: float, v: float, dpsi: float, ev: float, length: float,
           width: float) -> None:
    cd, sd = math.cos(dpsi), math.sin(dpsi)
    out[o:o + VEHICLE_FEATURES] = (1.0, fwd / 30.0, left / 30.0, (v * cd - ev) / 10.0, v * sd / 10.0, cd, sd,
                                   length / 10.0, width / 3.0)


def city_obs(route: CityRoute, ego_x: float, ego_y: float, ego_heading: float, ego_speed: float, steer: float,
             accel_cmd: float, s: float, d: float, heading_error: float, goal_s: float, goal_distance: float,
             traffic: Traffic, traffic_sd: tuple[np.ndarray, np.ndarray], signal_state: str | None,
             max_speed: float, max_steer: float, ego_length: float, ego_width: float) -> np.ndarray:
    """The "city-v1" observation (module docstring), float32 (CITY_OBS_SIZE,)."""
    out = np.zeros(CITY_OBS_SIZE, np.float32)
    road, lanes = route.road, route.lanes
    i = route.index(s)
    k, col = int(lanes.seg_of[i]), lanes.column_of(i, d)
    right, left = float(lanes.right[i]), float(lanes.left[i])
    hw = max(0.5 * (left - right), 0.5)
    mid = 0.5 * (left + right)
    lane_d = float(lanes.lane_d[i, col])
    look = []
    n = len(road.s)
    for ahead in (5.0, 15.0, 30.0):
        j = min(int(round((s + ahead) / route.spacing)), n - 1) if s + ahead > 0 else 0
        look.append(((float(road.heading[j]) - ego_heading + math.pi) % (2 * math.pi) - math.pi) / 0.5)
    out[:EGO_FEATURES] = (
        ego_speed / max_speed, steer / max_steer, (d - lane_d) / (0.5 * route.lane_width(s, col)), (d - mid) / hw,
        heading_error / 0.5, (goal_s - s) / goal_distance, look[0], look[1], look[2],
        (left - d) / hw, (d - right) / hw, accel_cmd,
    )
    # vehicles: along the route (lane roles) or not (the two extra blocks)
    c, sn = math.cos(ego_heading), math.sin(ego_heading)
    hl, hwid = 0.5 * ego_length, 0.5 * ego_width
    roles: list[tuple[float, int] | None] = [None] * len(LANE_ROLES)
    others: list[tuple[float, int]] = []
    s_v, d_v = traffic_sd
    gaps = []
    for m in range(len(traffic)):
        dx, dy = traffic.x[m] - ego_x, traffic.y[m] - ego_y
        f, lt = c * dx + sn * dy, c * dy - sn * dx
        gf = math.copysign(max(abs(f) - hl - 0.5 * traffic.length[m], 0.0), f)
        gl = math.copysign(max(abs(lt) - hwid - 0.5 * traffic.width[m], 0.0), lt)
        gaps.append((gf, gl, f >= 0.0))
        sv, dv = float(s_v[m]), float(d_v[m])
        iv = route.index(sv)
        along = (0.0 <= sv <= road.length and float(lanes.right[iv]) - 0.5 <= dv <= float(lanes.left[iv]) + 0.5
                 and heading_gap(traffic.heading[m], float(road.heading[iv])) < ALIGNED_RAD)
        dist2 = gf * gf + gl * gl
        if along:
            rel = int(round((dv - route.path_d(k, col, sv)) / route.lane_width(sv, lanes.column_of(iv, dv))))
            base = _ROLE_BASE.get(rel)
            if base is None:
                continue
            j = base + (0 if f >= 0.0 else 1)
            if roles[j] is None or dist2 < roles[j][0]:
                roles[j] = (dist2, m)
        else:
            others.append((dist2, m))
    others.sort()
    blocks = [r[1] if r is not None else None for r in roles] + [m for _, m in others[:EXTRA_BLOCKS]]
    for j, m in enumerate(blocks):
        if m is None:
            continue
        gf, gl, _ = gaps[m]
        _block(out, EGO_FEATURES + VEHICLE_FEATURES * j, gf, gl, traffic.speed[m], traffic.heading[m] - ego_heading,
               ego_speed, traffic.length[m], traffic.width[m])
    o = EGO_FEATURES + VEHICLE_FEATURES * (len(LANE_ROLES) + EXTRA_BLOCKS)
    sig = route.next_signal(s, k, col)
    if sig is not None and signal_state is not None:
        red, yellow, green = signal_flags(signal_state)
        out[o:o + 5] = (1.0, (sig.stop_s - s) / 100.0, red, yellow, green)
    else:
        out[o + 1] = LOOK_M / 100.0
    dist_j, inside = route.next_junction(s, k)
    seg = route.segments[k]
    cont = seg.junction or seg.continues[col]
    out[o + 5:o + CITY_FEATURES] = (min(dist_j, LOOK_M) / 100.0, float(inside), min(seg.s1 - s, LOOK_M) / 100.0,
                                    float(cont), 0.0 if cont else (route.continuing(k, col) - col) / 2.0)
    np.minimum(out, 5.0, out=out)
    np.maximum(out, -5.0, out=out)
    return out


def build_city_route(spec) -> CityRoute:  # noqa: ANN001 - a ScenarioSpec with .city
    """The CityRoute of a city spec; ScenarioError naming the spec and the field when the route is bad."""
    from hiril.env.network import RouteError, build_route, read_net, resolve_route
    from hiril.env.scenario import ScenarioError

    city = spec.city
    net = read_net(str(spec.network))
    try:
        edges = resolve_route(net, None if city.edges is None else list(city.edges), city.start, city.goal)
        road, lanes = build_route(net, edges, spec.ego.lane)
    except RouteError as exc:
        raise ScenarioError(f"{spec.path}: {exc} (network {spec.network})") from None
    first = lanes.segments[0]
    if spec.ego.s[1] + 2.5 > first.s1:
        raise ScenarioError(f"{spec.path}: field 'ego.s' must stay on the first route edge {first.id!r} "
                            f"({first.s1:.1f} m long), got {list(spec.ego.s)}")
    if spec.ego.s[1] + spec.goal_distance_m > road.length:
        raise ScenarioError(f"{spec.path}: field 'goal_distance_m' puts the goal beyond the route end: the route is "
                            f"{road.length:.1f} m, the ego starts at up to {spec.ego.s[1]} m")
    return CityRoute(road, lanes)


def off_route(route: CityRoute, s: float, d: float, x: float, y: float) -> bool:
    """The ego's centre is off the drivable strip and outside every route junction, or off either route end."""
    if not 0.0 <= s <= route.road.length:
        return True
    i = route.index(s)
    if route.lanes.on_strip(i, d):
        return False
    return not route.lanes.in_junction_area(s, x, y)


def static_extra(route: CityRoute, s_lo: float, s_hi: float, spacing_m: float = 2.0) -> dict:
    """The route's lane layout for scripted drivers (Scene.extra["city_road"]), plain lists.

    "s": sample positions (m, every ``spacing_m`` in [s_lo, s_hi]); "lane_d": per sample the
    columns' centre offsets (rightmost first); "segments": per segment its s range, whether it is a
    junction, per column where it leads ("next_col", None: leaves the route), its signal
    ([tls, link] or None) and SUMO link state, and a junction's shape ("polygon", world metres, or None).
    """
    i0, i1 = route.index(s_lo), route.index(s_hi)
    step = max(int(round(spacing_m / route.spacing)), 1)
    idx = list(range(i0, i1 + 1, step))
    return {
        "s": [round(float(route.road.s[i]), 3) for i in idx],
        "seg": [int(route.lanes.seg_of[i]) for i in idx],
        "lane_d": [[round(v, 3) for v in route.lanes.columns(i)] for i in idx],
        "segments": [{"id": seg.id, "junction": seg.junction, "s0": round(seg.s0, 3), "s1": round(seg.s1, 3),
                      "next_col": list(seg.next_col), "tls": [list(t) if t else None for t in seg.tls],
                      "link_state": list(seg.link_state),
                      "lane_width": [round(float(w), 3) for w in _seg_widths(route, seg)],
                      "polygon": None if seg.polygon is None else np.round(seg.polygon, 2).tolist()}
                     for seg in route.segments],
    }


def _seg_widths(route: CityRoute, seg) -> list[float]:  # noqa: ANN001
    i = route.index(0.5 * (seg.s0 + seg.s1))
    return [float(w) if w == w else route.road.lane_width for w in route.lanes.lane_w[i, :len(seg.lanes)]]


def city_step_state(route: CityRoute, read_signal: Callable[[str], str], i: int, s: float,
                    d: float) -> dict[str, Any]:
    """Where the ego is this step (reference sample ``i``, route coordinates s, d): its segment and column,
    the next signal on its lane path and that signal's state character (``read_signal``: tls id -> state)."""
    k, col = int(route.lanes.seg_of[i]), route.lanes.column_of(i, d)
    sig = route.next_signal(s, k, col)
    state = None
    if sig is not None:
        text = read_signal(sig.tls)
        state = text[sig.link] if sig.link < len(text) else None
    return {"segment": k, "column": col, "signal": sig, "signal_state": state}


def signal_states(route: CityRoute, read_signal: Callable[[str], str], s: float, behind_m: float = 30.0,
                  ahead_m: float = 80.0) -> dict[tuple[str, int], str]:
    """(tls, link) -> state character of the route's signals whose stop line lies within [s - behind, s + ahead]."""
    out: dict[tuple[str, int], str] = {}
    seen: dict[str, str] = {}
    for seg in route.segments:
        if seg.junction or not s - behind_m <= seg.s1 <= s + ahead_m:
            continue
        for tls in seg.tls:
            if tls is None:
                continue
            if tls[0] not in seen:
                seen[tls[0]] = read_signal(tls[0])
            if tls[1] < len(seen[tls[0]]):
                out[tls] = seen[tls[0]][tls[1]]
    return out


def city_road_info(route: CityRoute, start_s: float, goal_s: float) -> RoadInfo:
    """RoadInfo of a city route: lanes are the columns (rightmost first) where they exist; lane_offsets and
    lane_widths are those at the ego's start (the layout along the route: Scene.extra["city_road"])."""
    r, lanes = route.road, route.lanes
    lo, hi = max(start_s - 20.0, 0.0), min(goal_s + 40.0, r.length)
    idx = np.arange(route.index(lo), route.index(hi) + 1, 4)  # 2 m spacing

    def pts(d: np.ndarray, rows: np.ndarray) -> list[list[float]]:
        t = r.tangent[rows]
        xy = r.centre[rows] + d[:, None] * np.stack([-t[:, 1], t[:, 0]], axis=1)
        return np.round(xy, 3).tolist()

    centres = []
    for c in range(r.num_lanes):
        rows = idx[~np.isnan(lanes.lane_d[idx, c])]
        centres.append(pts(lanes.lane_d[rows, c], rows))
    cols0 = lanes.columns(route.index(start_s))
    ig = route.index(goal_s)
    gx0, gy0, _ = r.point_at(goal_s, float(lanes.right[ig]))
    gx1, gy1, _ = r.point_at(goal_s, float(lanes.left[ig]))
    return RoadInfo(
        num_lanes=r.num_lanes, lane_width=r.lane_width,
        lane_widths=[route.lane_width(start_s, c) for c in range(len(cols0))], lane_centres=centres,
        lane_offsets=cols0, left_edge=pts(lanes.left[idx], idx), right_edge=pts(lanes.right[idx], idx),
        centre=np.round(r.centre, 3).tolist(), centre_spacing=float(r.s[1]),
        goal_line=[[gx0, gy0], [gx1, gy1]], goal_s=goal_s, start_s=start_s)
