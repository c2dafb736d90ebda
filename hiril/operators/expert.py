"""ExpertDriver: a privileged scripted driver (lane keeping + car following + lane changes).

Three separate controllers, each a small pure function with its gains in a config:

* lateral: pure pursuit on the target lane's centre line (rear-axle reference),
  delta = atan(2 L sin(alpha) / L_d), L_d = lookahead_base_m + lookahead_gain_s * v;
* longitudinal: IDM (Treiber et al., 2000) on the nearest leader in the current and
  the target lane, a = a_max [1 - (v / v0)^delta - (s* / s)^2],
  s* = s0 + v T + v dv / (2 sqrt(a_max b));
* lane change: when the leader is close and slower than the desired speed, move to an
  adjacent lane (left first) whose leader is farther/faster and whose gaps ahead and
  behind are safe; commit until the new lane centre is reached, then a cooldown.

On city routes (scenes with ``extra["city_road"]``) hiril.operators.city_expert picks the lane
(the one that follows the route) and adds stop lines, yielding and curve speeds to the IDM.

It is deterministic (the seed is unused); erroneous/novice operators wrap it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hiril.env.kinematics import VehicleModel
from hiril.env.scene import EgoState, Scene, VehicleState
from hiril.operators.city_expert import CityConfig, CityDriver


@dataclass(frozen=True)
class LateralConfig:
    """Pure-pursuit lane keeping."""

    lookahead_base_m: float = 4.0
    """Look-ahead distance at standstill (m)."""
    lookahead_gain_s: float = 0.9
    """Extra look-ahead per m/s of speed (s)."""

    def __post_init__(self) -> None:
        if self.lookahead_base_m <= 0 or self.lookahead_gain_s < 0:
            raise ValueError("LateralConfig: lookahead_base_m must be > 0 and lookahead_gain_s >= 0")


@dataclass(frozen=True)
class LongitudinalConfig:
    """IDM car following."""

    desired_speed: float = 7.0
    """v0 (m/s)."""
    time_headway: float = 1.2
    """T (s)."""
    min_gap: float = 3.0
    """s0, bumper-to-bumper standstill gap (m)."""
    max_accel: float = 2.0
    """a_max (m/s^2)."""
    comfort_decel: float = 3.0
    """b (m/s^2)."""
    delta: float = 4.0
    """Acceleration exponent."""

    def __post_init__(self) -> None:
        for name in ("desired_speed", "time_headway", "min_gap", "max_accel", "comfort_decel", "delta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LongitudinalConfig.{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class LaneChangeConfig:
    """When and where to change lanes."""

    trigger_gap_m: float = 25.0
    """Consider a change when the leader is nearer than this (m, bumper to bumper)."""
    min_speed_gain: float = 0.5
    """...and slower than desired_speed by at least this (m/s)."""
    front_gap_m: float = 10.0
    """Required gap to the new lane's leader (m)."""
    rear_gap_m: float = 6.0
    """Required gap to the new lane's follower (m)..."""
    rear_time_gap_s: float = 2.0
    """...plus this many seconds times the follower's closing speed."""
    cooldown_s: float = 3.0
    """Minimum time between two lane changes (s)."""
    done_tolerance_m: float = 0.3
    """Lateral distance to the target lane centre at which a change is complete (m)."""


@dataclass(frozen=True)
class ExpertConfig:
    """All gains of the expert driver."""

    lateral: LateralConfig = field(default_factory=LateralConfig)
    longitudinal: LongitudinalConfig = field(default_factory=LongitudinalConfig)
    lane_change: LaneChangeConfig = field(default_factory=LaneChangeConfig)
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    """Must match the env's EnvConfig.vehicle (steer and accel scaling)."""
    city: CityConfig = field(default_factory=CityConfig)
    """City routes only (hiril.operators.city_expert)."""


def centre_point(scene: Scene, s: float, d: float) -> tuple[float, float]:
    """World point at route coordinate (s, d) from the scene's centre polyline."""
    pts, sp = scene.road.centre, scene.road.centre_spacing
    i = min(max(int(round(s / sp)), 0), len(pts) - 2)
    (x0, y0), (x1, y1) = pts[i], pts[i + 1]
    tx, ty = x1 - x0, y1 - y0
    n = math.hypot(tx, ty)
    tx, ty = tx / n, ty / n
    ds = s - i * sp
    return x0 + ds * tx - d * ty, y0 + ds * ty + d * tx


def pure_pursuit_steer(scene: Scene, target_d: float, cfg: LateralConfig, model: VehicleModel,
                       lookahead: float | None = None) -> float:
    """Normalised steer command towards the lane at offset ``target_d`` (``lookahead``: L_d in m, else cfg's)."""
    ego = scene.ego
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    rear_back = model.wheelbase - model.rear_to_cg  # centre -> rear axle, roughly l_r
    rx, ry = ego.x - rear_back * c, ego.y - rear_back * s
    ld = cfg.lookahead_base_m + cfg.lookahead_gain_s * ego.speed if lookahead is None else lookahead
    tx, ty = centre_point(scene, ego.distance_along_route + ld, target_d)
    dx, dy = tx - rx, ty - ry
    alpha = math.atan2(-s * dx + c * dy, c * dx + s * dy)
    dist = max(math.hypot(dx, dy), 1e-3)
    delta = math.atan2(2.0 * model.wheelbase * math.sin(alpha), dist)
    return min(max(delta / model.max_steer, -1.0), 1.0)


def idm_accel(v: float, gap: float | None, v_leader: float, cfg: LongitudinalConfig) -> float:
    """IDM acceleration (m/s^2); ``gap`` None means a free road."""
    free = 1.0 - (v / cfg.desired_speed) ** cfg.delta
    if gap is None:
        return cfg.max_accel * free
    s_star = cfg.min_gap + max(0.0, v * cfg.time_headway
                               + v * (v - v_leader) / (2 * math.sqrt(cfg.max_accel * cfg.comfort_decel)))
    return cfg.max_accel * (free - (s_star / max(gap, 0.1)) ** 2)


def in_lane(o: VehicleState, lane_d: float, lane_width: float) -> bool:
    """Whether vehicle ``o`` overlaps the lane centred at ``lane_d`` laterally."""
    return abs(o.d - lane_d) < 0.5 * lane_width + 0.5 * o.width - 0.2


def neighbours(scene: Scene,
               lane_d: float) -> tuple[tuple[float, VehicleState] | None, tuple[float, VehicleState] | None]:
    """(gap, vehicle) of the nearest leader and follower in a lane (bumper-to-bumper gaps, m)."""
    ego: EgoState = scene.ego
    lead = follow = None
    for o in scene.others:
        if not in_lane(o, lane_d, scene.road.lane_width):
            continue
        ds = o.s - ego.distance_along_route
        gap = abs(ds) - 0.5 * (o.length + ego.length)
        if ds >= 0 and (lead is None or gap < lead[0]):
            lead = (gap, o)
        elif ds < 0 and (follow is None or gap < follow[0]):
            follow = (gap, o)
    return lead, follow


class ExpertDriver:
    """Privileged expert implementing hiril.operators.base.Operator."""

    name = "expert"

    def __init__(self, config: ExpertConfig | None = None) -> None:
        self.config = config or ExpertConfig()
        self.city = CityDriver(self.config.city)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.target_lane: int | None = None
        self._last_change_t = -math.inf
        self.city.reset()

    def act(self, scene: Scene) -> np.ndarray:
        if "city_road" in scene.extra:
            return self._act_city(scene)
        cfg, road, ego = self.config, scene.road, scene.ego
        if self.target_lane is None or self.target_lane >= road.num_lanes:
            self.target_lane = ego.lane_index
        self._maybe_change_lane(scene)
        target_d = road.lane_offsets[self.target_lane]
        steer = pure_pursuit_steer(scene, target_d, cfg.lateral, cfg.vehicle)
        accel = self._longitudinal(scene, target_d)
        return np.array([steer, cfg.vehicle.accel_command(accel)], dtype=np.float32)

    def _act_city(self, scene: Scene) -> np.ndarray:
        """City routes: the lane that follows the route, stop lines and curves (hiril.operators.city_expert)."""
        cfg, ego = self.config, scene.ego
        k, col = self.city.target_lane(scene)
        table = self.city.table(scene)
        ld = cfg.lateral.lookahead_base_m + cfg.lateral.lookahead_gain_s * ego.speed
        ld = min(ld, max(cfg.city.min_lookahead_m, cfg.city.lookahead_radius_frac * self.city.min_radius(scene, ld)))
        target_d = table.d_at(k, col, ego.distance_along_route + ld)
        steer = pure_pursuit_steer(scene, target_d, cfg.lateral, cfg.vehicle, ld)
        v_cap, leaders = self.city.constraints(scene, (k, col))
        lon = cfg.longitudinal
        if v_cap < lon.desired_speed:
            lon = replace(lon, desired_speed=max(v_cap, 1.0))
        accel = idm_accel(ego.speed, None, 0.0, lon)
        for gap, speed in leaders:
            accel = min(accel, idm_accel(ego.speed, gap, speed, lon))
        return np.array([steer, cfg.vehicle.accel_command(accel)], dtype=np.float32)

    def _longitudinal(self, scene: Scene, target_d: float) -> float:
        ego, lanes = scene.ego, {scene.road.lane_offsets[scene.ego.lane_index], target_d}
        accel = idm_accel(ego.speed, None, 0.0, self.config.longitudinal)
        for lane_d in lanes:
            lead, _ = neighbours(scene, lane_d)
            if lead is not None:
                accel = min(accel, idm_accel(ego.speed, lead[0], lead[1].speed, self.config.longitudinal))
        return accel

    def _maybe_change_lane(self, scene: Scene) -> None:
        lc, road, ego = self.config.lane_change, scene.road, scene.ego
        assert self.target_lane is not None
        if abs(ego.d - road.lane_offsets[self.target_lane]) > lc.done_tolerance_m:
            return  # a change is in progress
        if scene.t - self._last_change_t < lc.cooldown_s:
            return
        lead, _ = neighbours(scene, road.lane_offsets[self.target_lane])
        v0 = self.config.longitudinal.desired_speed
        if lead is None or lead[0] > lc.trigger_gap_m or lead[1].speed > v0 - lc.min_speed_gain:
            return
        for cand in (self.target_lane + 1, self.target_lane - 1):  # pass on the left first
            if 0 <= cand < road.num_lanes and self._safe(scene, road.lane_offsets[cand], lead):
                self.target_lane = cand
                self._last_change_t = scene.t
                return

    def _safe(self, scene: Scene, lane_d: float, current_lead: tuple[float, VehicleState]) -> bool:
        lc, ego = self.config.lane_change, scene.ego
        lead, follow = neighbours(scene, lane_d)
        if lead is not None:
            better = lead[0] > current_lead[0] + 5.0 or lead[1].speed > current_lead[1].speed + lc.min_speed_gain
            if lead[0] < lc.front_gap_m or not better:
                return False
        if follow is not None:
            closing = max(0.0, follow[1].speed - ego.speed)
            if follow[0] < lc.rear_gap_m + lc.rear_time_gap_s * closing:
                return False
        return True
