"""The expert's city driving: stop for red, yield at junctions, change lanes to follow the route.

Used by :class:`hiril.operators.expert.ExpertDriver` on city scenes (``scene.extra["city_road"]``,
the route's lane layout, and ``scene.extra["city"]``, where the ego is and its next signal; see
hiril.env.city).  The paper's controllers do the driving; this module chooses their targets:

* lane: the ego keeps its lane while it leads on along the route for ``plan_m`` ahead; where
  it does not (a turn lane, a lane drop ahead) it moves, one lane at a time, towards the
  nearest lane that leads on farthest, once the gaps there are safe (the paper's gap rule, the
  rear gap growing with the follower's closing speed and its own speed), and stops before the
  lane's end if they never are.  No lane change inside
  a junction, none within ``no_change_m`` of a junction's stop line (except to leave a lane
  that ends), and no overtaking: in towns a lane is chosen by where it goes.
* lateral: pure pursuit on that lane followed through the junctions ahead, so the car turns
  with its connection's internal lane;
* longitudinal: IDM on the minimum of: the leader on its lane path (any vehicle whose body
  overlaps the path ahead, crossing traffic inside a junction included), a stop line treated
  as a standing car when the signal is red, yellow with room to stop, or the junction must be
  yielded (a minor link: 'g' minor green, or an unsignalled 'm'/'s'/'='/'w' link, while a foe
  approaches or is inside it), and when the road beyond the junction is blocked; and a speed
  for the curvature ahead (lateral acceleration <= ``max_lateral_accel``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from hiril.env.scene import Scene, VehicleState

RED, YELLOW = "rRu", "yY"
YIELD_LINKS = "msw="
"""Unsignalled SUMO link states that must give way (minor, stop, all-way / equal, ...)."""


@dataclass(frozen=True)
class CityConfig:
    """Gains of the expert's city driving (speeds m/s, distances m, times s)."""

    max_lateral_accel: float = 1.5
    """Curve speed: v <= sqrt(a / curvature)."""
    curve_look_m: float = 30.0
    """How far ahead curves slow the car."""
    stop_margin_m: float = 1.0
    """The front bumper stops this far before a stop line."""
    yellow_decel: float = 3.0
    """Stop for yellow when the car can stop at this deceleration."""
    yield_look_m: float = 45.0
    """Foes this close to a junction's centre are considered."""
    yield_time_s: float = 2.5
    """Give way unless every foe reaches the junction this much later than the ego leaves it."""
    change_front_gap_m: float = 6.0
    change_rear_gap_m: float = 5.0
    change_rear_time_s: float = 3.0
    """Rear gap: change_rear_gap_m + this x the follower's closing speed (a change takes ~3 s) ..."""
    change_rear_headway_s: float = 0.5
    """... + this x the follower's speed."""
    plan_m: float = 250.0
    """A lane that ends within this distance ahead is left early, where the gaps allow."""
    no_change_m: float = 15.0
    """No discretionary lane change this close to a stop line."""
    lane_tolerance_m: float = 0.3
    min_lookahead_m: float = 2.5
    lookahead_radius_frac: float = 0.5
    """In a bend, pure pursuit looks at most this fraction of the tightest radius ahead (it cuts corners by
    about L_d^2 / 2R)."""
    aligned_rad: float = math.radians(45.0)


class RouteTable:
    """The static lane layout of ``scene.extra["city_road"]`` with lookups."""

    def __init__(self, raw: dict[str, Any]) -> None:
        self.s, self.seg, self.lane_d, self.segments = raw["s"], raw["seg"], raw["lane_d"], raw["segments"]
        self.spacing = self.s[1] - self.s[0] if len(self.s) > 1 else 1.0
        self.seg_rows: list[tuple[int, int]] = []
        for k in range(len(self.segments)):
            rows = [i for i, g in enumerate(self.seg) if g == k]
            self.seg_rows.append((rows[0], rows[-1]) if rows else (-1, -1))

    def row(self, s: float) -> int:
        return min(max(int(round((s - self.s[0]) / self.spacing)), 0), len(self.s) - 1)

    def continuing(self, k: int, col: int) -> int:
        nxt = self.segments[k]["next_col"]
        cands = [c for c in range(len(nxt)) if nxt[c] is not None]
        return min(cands, key=lambda c: (abs(c - col), c)) if cands else col

    def path(self, k: int, col: int, s_hi: float) -> list[tuple[int, int]]:
        """(segment, column) pairs of lane (k, col) followed to s_hi, or to where it leaves the route."""
        out = [(k, col)]
        while self.segments[k]["s1"] < s_hi and k + 1 < len(self.segments):
            nxt = self.segments[k]["next_col"][col]
            if nxt is None:
                break
            k, col = k + 1, nxt
            out.append((k, col))
        return out

    def reach(self, k: int, col: int) -> float:
        """How far along the route lane (k, col) leads without a lane change (m; inf: to the route end)."""
        while True:
            nxt = self.segments[k]["next_col"][col]
            if nxt is None:
                return self.segments[k]["s1"]
            if k + 1 >= len(self.segments):
                return math.inf
            k, col = k + 1, nxt

    def d_at(self, k: int, col: int, s: float) -> float:
        """Offset at ``s`` of lane (k, col) followed forward along the route (past where it leaves the
        route: its own end, so the car is never steered into a lane it has not checked)."""
        kk, cc = k, col
        if s >= self.segments[k]["s0"]:
            for seg_k, seg_c in self.path(k, col, s):
                kk, cc = seg_k, seg_c
                if s < self.segments[seg_k]["s1"]:
                    break
        lo, hi = self.seg_rows[kk]
        if lo < 0:
            return 0.0
        r = min(max(self.row(s), lo), hi)
        row = self.lane_d[r]
        return row[min(cc, len(row) - 1)]

    def width(self, k: int, col: int) -> float:
        w = self.segments[k]["lane_width"]
        return w[min(col, len(w) - 1)] if w else 3.2


class CityDriver:
    """Target lane and speed constraints of the expert on a city route (module docstring)."""

    def __init__(self, config: CityConfig | None = None) -> None:
        self.config = config or CityConfig()
        self._table: RouteTable | None = None
        self._raw_id: int | None = None
        self.reset()

    def reset(self) -> None:
        self.target: tuple[int, int] | None = None

    def table(self, scene: Scene) -> RouteTable:
        raw = scene.extra["city_road"]
        if self._raw_id != id(raw) or self._table is None:
            self._table, self._raw_id = RouteTable(raw), id(raw)
        return self._table

    # ------------------------------------------------------------------ lane
    def target_lane(self, scene: Scene) -> tuple[int, int]:
        """(segment, column) of the lane the ego should be in now."""
        t, city, ego, cfg = self.table(scene), scene.extra["city"], scene.ego, self.config
        k, col = city["segment"], city["column"]
        seg = t.segments[k]
        if seg["junction"]:
            self.target = (k, col)
            return self.target
        if self.target is None or self.target[0] != k:
            self.target = (k, col)
        tk, tc = self.target
        if abs(ego.d - t.d_at(tk, tc, ego.distance_along_route)) > cfg.lane_tolerance_m and tc != col:
            return self.target  # a change is in progress
        want = self._best_lane(t, k, tc, ego.distance_along_route)
        if want != tc:
            step = 1 if want > tc else -1
            cand = tc + step
            if self._safe(scene, t, k, cand):
                self.target = (k, cand)
        return self.target

    def _best_lane(self, t: RouteTable, k: int, col: int, s: float) -> int:
        """The column of segment ``k`` that leads on along the route farthest (up to plan_m ahead), nearest
        to ``col`` among those."""
        horizon = s + self.config.plan_m
        reach = [min(t.reach(k, c), horizon) for c in range(len(t.segments[k]["next_col"]))]
        best = max(reach)
        return min((c for c in range(len(reach)) if reach[c] >= best), key=lambda c: (abs(c - col), c))

    def _safe(self, scene: Scene, t: RouteTable, k: int, col: int) -> bool:
        cfg, ego = self.config, scene.ego
        for o in scene.others:
            if not self._on_lane(scene, t, k, col, o):
                continue
            ds = o.s - ego.distance_along_route
            gap = abs(ds) - 0.5 * (o.length + ego.length)
            if ds >= 0 and gap < cfg.change_front_gap_m:
                return False
            if ds < 0 and gap < (cfg.change_rear_gap_m + cfg.change_rear_time_s * max(0.0, o.speed - ego.speed)
                                 + cfg.change_rear_headway_s * o.speed):
                return False
        return True

    def _on_lane(self, scene: Scene, t: RouteTable, k: int, col: int, o: VehicleState) -> bool:
        """Whether ``o`` heads along the route and overlaps lane (k, col) followed to its s."""
        heading = self._road_heading(scene, o.s)
        if abs((o.heading - heading + math.pi) % (2 * math.pi) - math.pi) > self.config.aligned_rad:
            return False
        return abs(o.d - t.d_at(k, col, o.s)) < 0.5 * t.width(k, col) + 0.5 * o.width - 0.3

    @staticmethod
    def _road_heading(scene: Scene, s: float) -> float:
        pts, sp = scene.road.centre, scene.road.centre_spacing
        i = min(max(int(round(s / sp)), 0), len(pts) - 2)
        (x0, y0), (x1, y1) = pts[i], pts[i + 1]
        return math.atan2(y1 - y0, x1 - x0)

    # ------------------------------------------------------------------ speed
    def constraints(self, scene: Scene, target: tuple[int, int]) -> tuple[float, list[tuple[float, float]]]:
        """(speed cap from curves, [(gap, speed)] of things to follow or stop for) for the IDM."""
        t, city, ego, cfg = self.table(scene), scene.extra["city"], scene.ego, self.config
        s, v = ego.distance_along_route, ego.speed
        front = s + 0.5 * ego.length
        k, col = city["segment"], city["column"]
        leaders: list[tuple[float, float]] = []
        for kk, cc in {(k, col), target}:
            lead = self._path_leader(scene, t, kk, cc)
            if lead is not None:
                leaders.append(lead)
        # stop lines: red / yellow signals, junctions to yield at, blocked exits, the end of a lane that stops
        seg_k, seg_c = target
        path = t.path(seg_k, seg_c, s + 80.0)
        for (jk, _jc), (ek, ec) in zip(path[1:], path[:-1]):
            junc, edge = t.segments[jk], t.segments[ek]
            if not junc["junction"] or junc["s0"] < front - 0.5:
                continue
            stop_gap = junc["s0"] - front - cfg.stop_margin_m
            if stop_gap > 80.0:
                break
            sig = city.get("signal")
            state = None
            if sig is not None and sig["junction"] == jk:
                state = sig["state"]
            link = edge["link_state"][ec] if ec < len(edge["link_state"]) else ""
            stop = False
            if state is not None and state in RED:
                stop = True
            elif state is not None and state in YELLOW:
                stop = v * v / (2.0 * cfg.yellow_decel) < stop_gap + cfg.stop_margin_m
            elif (state == "g" or (state is None and link in YIELD_LINKS)) and self._foes(scene, t, jk, s):
                stop = True
            if not stop and self._exit_blocked(scene, t, path, jk):
                stop = True
            if stop:
                leaders.append((max(stop_gap, 0.0), 0.0))
                break
        last_k, last_c = path[-1]
        end = t.segments[last_k]
        if not end["junction"] and end["next_col"][last_c] is None and end["s1"] < s + 80.0:
            leaders.append((max(end["s1"] - front - cfg.stop_margin_m, 0.0), 0.0))  # the lane ends: wait there
        return self._curve_speed(scene, s), leaders

    def _path_leader(self, scene: Scene, t: RouteTable, k: int, col: int) -> tuple[float, float] | None:
        ego = scene.ego
        best = None
        c, sn = math.cos(ego.heading), math.sin(ego.heading)
        for o in scene.others:
            ds = o.s - ego.distance_along_route
            if ds <= 0.0 or ds > 60.0:
                continue
            if abs(o.d - t.d_at(k, col, o.s)) > 0.5 * t.width(k, col) + 0.5 * max(o.width, o.length) - 0.2:
                continue
            along = self._on_lane(scene, t, k, col, o)
            if not along:  # crossing or turning traffic: only its body counts, where it overlaps the path
                if abs(o.d - t.d_at(k, col, o.s)) > 0.5 * t.width(k, col) + 1.0:
                    continue
            gap = ds - 0.5 * (o.length + ego.length) if along else ds - 0.5 * ego.length - 0.5 * max(o.length, o.width)
            speed = o.speed * max(0.0, math.cos(o.heading) * c + math.sin(o.heading) * sn)
            if best is None or gap < best[0]:
                best = (gap, speed)
        return best

    def _foes(self, scene: Scene, t: RouteTable, jk: int, s: float) -> bool:
        """Whether a vehicle not driving along the route is in, or will soon be in, junction ``jk``."""
        cfg, ego = self.config, scene.ego
        junc = t.segments[jk]
        mid = 0.5 * (junc["s0"] + junc["s1"])
        cx, cy = self._point(scene, mid)
        t_clear = (junc["s1"] - s + ego.length) / max(ego.speed, 2.0)
        for o in scene.others:
            dx, dy = cx - o.x, cy - o.y
            dist = math.hypot(dx, dy)
            if dist > cfg.yield_look_m:
                continue
            heading = self._road_heading(scene, o.s)
            if (abs(o.s - mid) < 40.0 and abs(o.d) < 8.0
                    and abs((o.heading - heading + math.pi) % (2 * math.pi) - math.pi) < cfg.aligned_rad):
                continue  # drives along the route: followed, not yielded to
            closing = o.speed * (math.cos(o.heading) * dx + math.sin(o.heading) * dy) / max(dist, 1e-3)
            if dist < 0.5 * max(junc["s1"] - junc["s0"], 6.0) + 2.0:
                return True  # in the junction now
            if closing > 0.5 and dist / closing < t_clear + cfg.yield_time_s:
                return True
        return False

    def _exit_blocked(self, scene: Scene, t: RouteTable, path: list[tuple[int, int]], jk: int) -> bool:
        """Whether a standing car right behind junction ``jk`` on the path leaves no room to clear it."""
        idx = [p[0] for p in path].index(jk)
        if idx + 1 >= len(path):
            return False
        ek, ec = path[idx + 1]
        s1 = t.segments[jk]["s1"]
        for o in scene.others:
            if o.speed < 1.0 and 0.0 <= o.s - s1 < 0.5 * o.length + scene.ego.length + 1.5 \
                    and self._on_lane(scene, t, ek, ec, o):
                return True
        return False

    def _point(self, scene: Scene, s: float) -> tuple[float, float]:
        pts, sp = scene.road.centre, scene.road.centre_spacing
        i = min(max(int(round(s / sp)), 0), len(pts) - 1)
        return pts[i][0], pts[i][1]

    def min_radius(self, scene: Scene, ahead_m: float) -> float:
        """The tightest radius of the reference line within ``ahead_m`` + 5 m (m; inf on a straight)."""
        pts, sp = scene.road.centre, scene.road.centre_spacing
        step = max(int(round(2.0 / sp)), 1)
        i0 = min(max(int(round(scene.ego.distance_along_route / sp)), 0), len(pts) - 1)
        kappa, prev = 0.0, None
        for i in range(i0, min(i0 + int((ahead_m + 5.0) / sp), len(pts) - step - 1), step):
            (x0, y0), (x1, y1) = pts[i], pts[i + step]
            h = math.atan2(y1 - y0, x1 - x0)
            if prev is not None:
                kappa = max(kappa, abs((h - prev + math.pi) % (2 * math.pi) - math.pi) / (step * sp))
            prev = h
        return 1.0 / kappa if kappa > 1e-4 else math.inf

    def _curve_speed(self, scene: Scene, s: float) -> float:
        """The fastest speed from which every curve within curve_look_m can be taken (braking at 2 m/s^2)."""
        cfg = self.config
        pts, sp = scene.road.centre, scene.road.centre_spacing
        step = max(int(round(2.0 / sp)), 1)
        i0 = min(max(int(round(s / sp)), 0), len(pts) - 1)
        best = math.inf
        prev = None
        for i in range(i0, min(i0 + int(cfg.curve_look_m / sp), len(pts) - step - 1), step):
            (x0, y0), (x1, y1) = pts[i], pts[i + step]
            h = math.atan2(y1 - y0, x1 - x0)
            if prev is not None:
                kappa = abs((h - prev + math.pi) % (2 * math.pi) - math.pi) / (step * sp)
                if kappa > 1e-3:
                    v_c = math.sqrt(cfg.max_lateral_accel / kappa)
                    best = min(best, math.sqrt(v_c * v_c + 2.0 * 2.0 * max((i - i0) * sp - 2.0, 0.0)))
            prev = h
        return best
