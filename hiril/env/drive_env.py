"""DriveEnv: the ego drives ~100 m through IDM traffic on SUMO, paper §6.1.

Action Box([-1, 1]^2) = (steer, accel), see hiril.env.kinematics.  Each step: clip the
action (NaN/inf -> ValueError), integrate the bicycle model in Python, place the ego
in SUMO (EnvConfig.ego_placement: moveTo by lane and distance, or moveToXY(keepRoute=2))
+ setSpeed (speed mode 32, lane-change mode 0) so the IDM traffic reacts to it, step SUMO, read the traffic
through one context subscription, then check termination:

* collision: SUMO reports one with the ego, or the ego's box overlaps another's;
* off_road: the ego's centre is farther than half the road width from the centre line,
  or before the route start / past its end;
* goal_reached: the ego's centre crossed the goal line (success if neither of the above);
* truncation (info["timeout"]) when the scenario's time limit is reached.

SUMO runs on one of two backends (EnvConfig.backend, hiril.env.sumo_sim): libsumo, linked
into this process, fast but one simulation per process; or traci, a ``sumo`` child process
over a loopback socket, any number per process at a round trip per call. The default
"auto" gives the first live env of a process libsumo and every further one traci, so
gymnasium's check_env and SyncVectorEnv work; same seed, same trajectory on either.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from hiril.env.city import (
    CITY_OBS_SIZE,
    CityRoute,
    build_city_route,
    city_obs,
    city_road_info,
    city_step_state,
    off_route,
    signal_states,
    static_extra,
)
from hiril.env.collision import first_overlap
from hiril.env.kinematics import VehicleModel, bicycle_step
from hiril.env.observation import (
    LANE_ROLES,
    BevRasteriser,
    EgoFrame,
    Traffic,
    check_slots,
    kinematic_obs,
    kinematic_size,
)
from hiril.env.raster import build_raster
from hiril.env.render import EGO_COLOUR, VCLASS_COLOURS, TopDownRenderer
from hiril.env.reward import TERMS, RewardConfig, reward_terms
from hiril.env.road import VehicleType, load_additional, load_road
from hiril.env.scenario import ScenarioError, load_scenario
from hiril.env.scene import EgoState, RoadInfo, Scene, VehicleState
from hiril.env.sumo_sim import BACKENDS, EGO_ID, SumoSim, base_type
from hiril.env.traffic import sample_placements

log = logging.getLogger(__name__)
OBS_MODES = ("kinematic", "bev")
OBS_BOUNDS = {"kinematic": (-5.0, 5.0), "bev": (0.0, 1.0)}
"""(low, high) of the observation_space Box of each mode (hiril.experiments.export writes it without an env)."""


@dataclass(frozen=True)
class EnvConfig:
    """Tunables of DriveEnv (the scenario spec holds the task itself)."""

    step_length: float = 0.1
    """Simulation step (s)."""
    k_nearest: int = 6
    """Vehicle blocks in the kinematic observation (6 with obs_slots="lanes", one per role)."""
    obs_gaps: bool = True
    """Kinematic observation: other vehicles' positions as bumper-to-bumper gaps (default), or as
    centre offsets (False: the observation of the earliest runs, docs/changelog.md; hiril.env.observation)."""
    obs_slots: str = "lanes"
    """Kinematic observation: which vehicle goes into which block. "lanes" (default, K = 6): one
    block per role, leader and follower in the ego's lane and in the lanes left and right of it.
    "nearest": the K nearest by gap, nearest first, the observation of earlier runs
    (hiril.env.observation; why: docs/hiril.md)."""
    context_range_m: float = 100.0
    """Radius of SUMO's context subscription around the ego (m): the vehicles the env sees."""
    bev_size: int = 64
    """BEV height = width (pixels)."""
    bev_resolution: float = 0.75
    """BEV metres per pixel."""
    bev_ego_row: int = 48
    """BEV row of the ego centre (0 = top = ahead): 36 m ahead, 12 m behind at the defaults."""
    time_limit_s: float | None = None
    """Overrides the scenario's time_limit_s when set."""
    ego_placement: str = "auto"
    """How the ego is put into SUMO each step. "moveTo": lane + position along it (front bumper
    identical to "moveToXY" to 1e-4 m), only without the lateral offset inside the lane, which
    SUMO's lane-based IDM and collision check do not use; single-edge routes only; ~30-100 us
    cheaper per step (bench/env.py: 1.4-2x the steps/s). "moveToXY": moveToXY(keepRoute=2) with
    x, y and angle, so SUMO sees the ego's true pose (ARCHITECTURE §4; which runs used it:
    docs/changelog.md). "auto" (default): "moveTo"
    on a single-edge route (S0-S5), "moveToXY" on a route of several edges (the city scenarios).
    tests/env/test_placement.py steps both side by side: the same terminations, collisions and
    lane departures on every step, the ego's features equal, the traffic's within 1e-2. The env's
    own oriented-box test uses the true pose in all of them."""
    backend: str = "auto"
    """Which SUMO runs the env (hiril.env.sumo_sim). "auto" (default): libsumo if no other live
    env of this process holds it (libsumo runs one simulation per process), else traci.
    "libsumo": in-process, the fast one; a second live libsumo env raises RuntimeError.
    "traci": a ``sumo`` child process over a loopback TCP connection, any number per process,
    slower by a socket round trip per SUMO call (bench/env.py). Same seed, same trajectory on both."""
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if not 0.0 < self.step_length <= 1.0:
            raise ValueError(f"EnvConfig.step_length must be in (0, 1] s, got {self.step_length}")
        if self.k_nearest < 0:
            raise ValueError(f"EnvConfig.k_nearest must be >= 0, got {self.k_nearest}")
        check_slots(self.obs_slots, "EnvConfig.obs_slots")
        if self.obs_slots == "lanes" and self.k_nearest != len(LANE_ROLES):
            raise ValueError(f"EnvConfig.obs_slots='lanes' has one block per role, {len(LANE_ROLES)} in all "
                             f"({', '.join(LANE_ROLES)}): set k_nearest={len(LANE_ROLES)} (got {self.k_nearest}), or "
                             f"obs_slots='nearest' for the k nearest vehicles")
        if self.context_range_m <= 0:
            raise ValueError(f"EnvConfig.context_range_m must be > 0, got {self.context_range_m}")
        if self.bev_size < 8 or self.bev_resolution <= 0:
            raise ValueError("EnvConfig.bev_size must be >= 8 and bev_resolution > 0")
        if self.ego_placement not in ("auto", "moveToXY", "moveTo"):
            raise ValueError(f"EnvConfig.ego_placement must be 'auto', 'moveToXY' or 'moveTo', got "
                             f"{self.ego_placement!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"EnvConfig.backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.time_limit_s is not None and self.time_limit_s <= 0:
            raise ValueError(f"EnvConfig.time_limit_s must be > 0 or None, got {self.time_limit_s}")


class DriveEnv(gym.Env):
    """SUMO driving task; see the module docstring.

    ``time_limit_s`` and ``backend`` override the config's fields when given (gymnasium.make
    passes them as keyword arguments); :attr:`backend` is the backend this env got.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str | int = "s0", obs: str = "kinematic", render_mode: str | None = None,
                 config: EnvConfig | None = None, time_limit_s: float | None = None,
                 backend: str | None = None) -> None:
        if obs not in OBS_MODES:
            raise ValueError(f"obs must be one of {OBS_MODES}, got {obs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        cfg = config or EnvConfig()
        overrides = {k: v for k, v in (("time_limit_s", time_limit_s), ("backend", backend)) if v is not None}
        if overrides:
            cfg = EnvConfig(**{**cfg.__dict__, **overrides})
        self.cfg, self.obs_mode, self.render_mode = cfg, obs, render_mode
        self.spec_ = spec = load_scenario(scenario)
        self.city: CityRoute | None = None
        """City specs (hiril.env.city): the route through the network; None on the paper's road."""
        if spec.city is None:
            self.vtypes, routes = load_additional(spec.additional)
            self._check_spec(routes)
            self.road = load_road(spec.network, routes[spec.route])
            self._route_edges = routes[spec.route]
        else:
            self.vtypes, _ = load_additional(spec.additional)
            self._check_spec({spec.route: []})
            self.city = build_city_route(spec)
            self.road = self.city.road
            self._route_edges = list(self.city.lanes.edges)
        self.obs_version = "paper" if spec.city is None else spec.city.observation
        """Which observation layout this env gives: "paper" (S0-S5's) or a city version such as "city-v1"."""
        if cfg.ego_placement == "moveTo" and len(self._route_edges) != 1:
            raise ValueError(f"EnvConfig.ego_placement='moveTo' needs a single-edge route; {spec.path} route "
                             f"{spec.route!r} has {len(self._route_edges)} edges: use 'moveToXY' or 'auto'")
        single = self.city is None and len(self._route_edges) == 1
        self.ego_placement = cfg.ego_placement if cfg.ego_placement != "auto" else "moveTo" if single else "moveToXY"
        """The placement in force (EnvConfig.ego_placement with "auto" resolved)."""
        if spec.city is None:
            self._check_lanes()
        self.model = cfg.vehicle
        self.max_steps = int(round((cfg.time_limit_s or spec.time_limit_s) / cfg.step_length))
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._bev: BevRasteriser | None = None
        if obs == "kinematic":
            size = kinematic_size(cfg.k_nearest) if self.city is None else CITY_OBS_SIZE
            if self.city is not None and (cfg.obs_slots != "lanes" or not cfg.obs_gaps):
                raise ValueError(f"{spec.path}: the city observation ({self.obs_version}) has lane-role blocks with "
                                 "gaps only: use EnvConfig(obs_slots='lanes', obs_gaps=True) (the defaults)")
            self.observation_space = gym.spaces.Box(*OBS_BOUNDS["kinematic"], (size,), np.float32)
        else:
            bev_cls = BevRasteriser
            if self.city is not None:
                from hiril.env.city_raster import CityBevRasteriser as bev_cls  # noqa: N813
            self._bev = bev_cls(self._build_raster(), cfg.bev_size, cfg.bev_resolution, cfg.bev_ego_row,
                                self.model.max_speed, self.model.length, self.model.width)
            self.observation_space = gym.spaces.Box(*OBS_BOUNDS["bev"], self._bev.shape, np.float32)
        self._renderer: TopDownRenderer | None = None
        self._lengths = {k: v.length for k, v in self.vtypes.items()}
        self._sim: SumoSim | None = SumoSim(spec, cfg.step_length, cfg.context_range_m, cfg.backend)
        self.backend = self._sim.backend  # "libsumo" or "traci"
        self._reset_done = False

    def _build_raster(self):  # noqa: ANN202 - RoadRaster
        if self.city is None:
            return build_raster(self.road)
        from hiril.env.city_raster import build_city_raster

        return build_city_raster(self.city, self.spec_.network)

    def _check_spec(self, routes: dict[str, list[str]]) -> None:
        spec = self.spec_
        if spec.route not in routes:
            raise ScenarioError(f"{spec.path}: field 'route' {spec.route!r} is not defined in {spec.additional}")
        needed = {EGO_ID} | {t for v in spec.traffic for t in v.type_names}
        if spec.random_traffic:
            needed |= {t for t, _ in spec.random_traffic.types}
        missing = sorted(needed - set(self.vtypes))
        if missing:
            raise ScenarioError(f"{spec.path}: field 'additional' ({spec.additional}) lacks vType(s) {missing}")
        self._check_fixed_overlap()
        ego_t = self.vtypes[EGO_ID]
        if abs(ego_t.length - self.cfg.vehicle.length) > 1e-6 or abs(ego_t.width - self.cfg.vehicle.width) > 1e-6:
            raise ScenarioError(f"{spec.additional}: vType 'ego' must have length/width "
                                f"{self.cfg.vehicle.length}/{self.cfg.vehicle.width} (EnvConfig.vehicle)")

    def _check_fixed_overlap(self) -> None:
        """Fixed vehicles (and the ego) whose bodies could overlap at the start, each at its longest vType
        and its closest start: a spec error now instead of SUMO teleporting one of them in some episode."""
        spec = self.spec_
        bodies = [("ego", spec.ego.lane, spec.ego.s, self.vtypes[EGO_ID].length)]
        bodies += [(f"traffic[{i}]", v.lane, v.s, max(self.vtypes[t].length for t in v.type_names))
                   for i, v in enumerate(spec.traffic)]
        for j, (name, lane, (lo, hi), length) in enumerate(bodies):
            for other, lane2, (lo2, hi2), length2 in bodies[:j]:
                closest = max(lo - hi2, lo2 - hi, 0.0)  # of the two centres' ranges
                if lane == lane2 and closest < 0.5 * (length + length2):
                    raise ScenarioError(f"{spec.path}: field '{name}' can overlap '{other}' in lane {lane} (centres "
                                        f"{closest:.1f} m apart, bodies {length:.1f} m and {length2:.1f} m long): "
                                        "move one, or leave the longer vTypes out of its type mixture")

    def _check_lanes(self) -> None:
        spec, n = self.spec_, self.road.num_lanes
        fields = [("ego.lane", spec.ego.lane)] + [(f"traffic[{i}].lane", v.lane) for i, v in enumerate(spec.traffic)]
        if spec.random_traffic:
            fields += [("random_traffic.lanes", max(spec.random_traffic.lanes))]
        for name, lane in fields:
            if lane >= n:
                raise ScenarioError(f"{spec.path}: field '{name}' is lane {lane} "
                                    f"but the road has {n} lanes (0..{n - 1})")

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        sim = self._require_sim()
        if self.city is None:
            ego_p, others = sample_placements(self.spec_, self.vtypes, self.road.num_lanes, self.np_random)
            sim.reset(ego_p, self.model.length, others, self._lengths)
            d0 = self.road.lane_offset(ego_p.lane)
        else:
            d0, ego_p = self._reset_city(sim)
        self._x, self._y, self._psi = self.road.point_at(ego_p.s, d0)
        self._v, self._steer, self._steer_cmd, self._accel_cmd = ego_p.speed, 0.0, 0.0, 0.0
        self._s, self._d, self._idx = self.road.project(self._x, self._y)
        self._start_s, self._goal_s = self._s, self._s + self.spec_.goal_distance_m
        if self._goal_s > self.road.length:
            raise ScenarioError(f"{self.spec_.path}: field 'goal_distance_m' puts the goal beyond the route end")
        self._t_step, self._clipped, self._red_runs = 0, 0, 0
        self._static_ids: list[str] | None = None
        self._sd_of: Traffic | None = None
        self._traffic = self._read_traffic()
        self._city_state = None if self.city is None else city_step_state(
            self.city, self._require_sim().signal_state, self._idx, self._s, self._d)
        self._road_info: RoadInfo | None = None
        self._city_extra: dict[str, Any] | None = None
        self._reset_done = True
        info = self._info(dict.fromkeys(TERMS, 0.0), False, None, False, False, False)
        info.update(scenario=self.spec_.name, seed=seed)
        return self._observe(), info

    def _reset_city(self, sim: SumoSim) -> tuple[float, Any]:
        """City reset: the ego's start from the spec, then a demand start time and a SUMO seed, both from the
        env's generator; returns (the ego lane's offset d, the ego's placement)."""
        assert self.city is not None
        spec, rng = self.spec_, self.np_random
        ego_p, _ = sample_placements(spec, self.vtypes, 1 + spec.ego.lane, rng)
        demand = spec.city.demand
        begin = float(rng.integers(int(demand.begin_s[0]), int(demand.begin_s[1]) + 1)) if demand else 0.0
        sumo_seed = int(rng.integers(0, 2**31 - 1))
        first = self.city.segments[0]
        col = first.sumo_index.index(spec.ego.lane)
        sim.reset_city(ego_p, self.model.length, self._route_edges, first.lanes[col], begin, sumo_seed)
        self._episode_begin, self._sumo_seed = begin, sumo_seed
        return float(self.city.lanes.lane_d[self.city.index(ego_p.s), col]), ego_p

    def _command(self, action: Any) -> tuple[float, float]:
        """(steer, accel) commands of one action: NaN/inf -> ValueError, out of range -> clipped."""
        a = np.asarray(action)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) = (steer, accel), got shape {a.shape}")
        steer_cmd, accel_cmd = float(a[0]), float(a[1])
        if not (math.isfinite(steer_cmd) and math.isfinite(accel_cmd)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}; actions must be finite in [-1, 1]")
        if not (-1.0 <= steer_cmd <= 1.0 and -1.0 <= accel_cmd <= 1.0):
            self._clipped += 1
            steer_cmd, accel_cmd = min(max(steer_cmd, -1.0), 1.0), min(max(accel_cmd, -1.0), 1.0)
        return steer_cmd, accel_cmd

    def step(self, action: Any, changes: Any = ()) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One step_length of simulated time.

        changes: optional late inputs within the step, [(fraction, action), ...] with
            0 < fraction < 1 increasing: from ``fraction * step_length`` on, the ego is driven
            by that action (zero-order hold; the bicycle model is integrated piecewise). The
            paced simulator worker uses this to apply a person's input at the moment it
            arrives instead of at the next step boundary. SUMO's traffic still steps once.
            Empty (the default, and the only form gymnasium wrappers pass): the usual step.
            With changes, ``info["applied_action"]`` is the time-weighted mean command.
        """
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        sim = self._require_sim()
        m = self.model
        if len(changes):
            steer_cmd, accel_cmd, mean_cmd = self._integrate_pieces(action, changes)
            delta = m.steer_angle(steer_cmd)
        else:  # the usual step: one command for the whole step
            steer_cmd, accel_cmd = self._command(action)
            delta = m.steer_angle(steer_cmd)
            self._x, self._y, self._psi, self._v = bicycle_step(
                self._x, self._y, self._psi, self._v, delta, m.acceleration(accel_cmd), self.cfg.step_length, m)
            mean_cmd = None
        s_prev = self._s
        self._s, self._d, self._idx = self.road.project(self._x, self._y, self._idx)
        steer_change = steer_cmd - self._steer_cmd
        self._steer, self._steer_cmd, self._accel_cmd = delta, steer_cmd, accel_cmd
        if self.city is not None:
            self._step_city_ego(sim)
        elif self.ego_placement == "moveTo":
            lane = self.road.lane_of(self._d)
            sim.move_ego_on_lane(self._route_edges[0], lane, self._s, self._v, m.length, self.road.length,
                                 self.cfg.step_length)
        else:
            sim.move_ego(self._x, self._y, self._psi, self._v, m.length, self.road.lane_of(self._d))
        sim.step()
        self._t_step += 1
        self._traffic = self._read_traffic()
        partner = self._collision_partner(sim)
        collision = partner is not None
        if self.city is None:
            # off the road sideways, or off either end of the route (e.g. after a U-turn)
            off_road = abs(self._d) > self.road.half_width or not 0.0 <= self._s <= self.road.length
        else:
            off_road = off_route(self.city, self._s, self._d, self._x, self._y)
            before = self._city_state
            self._city_state = city_step_state(self.city, self._require_sim().signal_state, self._idx, self._s, self._d)
            sig = before["signal"]
            if sig is not None and s_prev < sig.stop_s <= self._s and before["signal_state"] in "rRu":
                self._red_runs += 1
        goal = self._s >= self._goal_s
        terminated = collision or off_road or goal
        truncated = (not terminated) and self._t_step >= self.max_steps
        terms = reward_terms(self.cfg.reward, self._s - s_prev, self._lane_offset(), self._lane_width(),
                             self._heading_error(), steer_change, self.cfg.step_length, goal, collision, off_road)
        info = self._info(terms, collision, partner, off_road, goal, truncated)
        if mean_cmd is not None:
            info["applied_action"] = mean_cmd
        if self.city is not None:
            info["red_lights_run"] = self._red_runs
        return self._observe(), float(sum(terms.values())), terminated, truncated, info

    def _integrate_pieces(self, action: Any, changes: Any) -> tuple[float, float, list[float]]:
        """Drive the bicycle model piecewise through a step with late inputs (see step); returns the
        last piece's (steer, accel) commands and the time-weighted mean command."""
        pieces = [(0.0, self._command(action))]
        for frac, act in changes:
            f = float(frac)
            if not pieces[-1][0] < f < 1.0:
                raise ValueError(f"changes must have increasing fractions in (0, 1), got {[c[0] for c in changes]}")
            pieces.append((f, self._command(act)))
        m = self.model
        mean_cmd = [0.0, 0.0]
        for i, (f0, (steer_i, accel_i)) in enumerate(pieces):
            f1 = pieces[i + 1][0] if i + 1 < len(pieces) else 1.0
            self._x, self._y, self._psi, self._v = bicycle_step(
                self._x, self._y, self._psi, self._v, m.steer_angle(steer_i), m.acceleration(accel_i),
                (f1 - f0) * self.cfg.step_length, m)
            mean_cmd[0] += (f1 - f0) * steer_i
            mean_cmd[1] += (f1 - f0) * accel_i
        steer_cmd, accel_cmd = pieces[-1][1]
        return steer_cmd, accel_cmd, mean_cmd

    def _info(self, terms: dict[str, float], collision: bool, partner: str | None, off_road: bool, goal: bool,
              timeout: bool) -> dict[str, Any]:
        return {
            "distance_travelled": self._s - self._start_s,
            "success": bool(goal and not (collision or off_road)),
            "collision": bool(collision),
            "collision_with": partner,
            "off_road": bool(off_road),
            "goal_reached": bool(goal),
            "timeout": bool(timeout),
            "reward_terms": terms,
            "clipped_actions": self._clipped,
            "t": self._t_step * self.cfg.step_length,
        }

    # ------------------------------------------------------------------ internals
    def _require_sim(self) -> SumoSim:
        if self._sim is None:
            raise RuntimeError("this DriveEnv is closed; create a new one")
        return self._sim

    def _step_city_ego(self, sim: SumoSim) -> None:
        """moveToXY onto the ego's route (keepRoute=1), with the SUMO lane index of its column as the hint."""
        assert self.city is not None
        k, col = self.city.column(self._s, self._d)
        seg = self.city.segments[k]
        sim.move_ego(self._x, self._y, self._psi, self._v, self.model.length, seg.sumo_index[col], keep_route=1)

    def _lane_offset(self) -> float:
        if self.city is not None:
            return self._d - float(self.city.lanes.lane_d[self._idx, self.city.lanes.column_of(self._idx, self._d)])
        return self._d - self.road.lane_offset(self.road.lane_of(self._d))

    def _lane_width(self) -> float:
        if self.city is None:
            return self.road.lane_width
        return self.city.lane_width(self._s, self.city.lanes.column_of(self._idx, self._d))

    def _traffic_sd(self) -> tuple[np.ndarray, np.ndarray]:
        """Route coordinates (s, d) of this step's traffic, computed once per step (observation and scene).

        City routes turn within a few metres, so their coarse search takes every 8th sample (4 m), not every 16th."""
        tr = self._traffic
        if self._sd_of is not tr:
            arr = tr.arrays()
            self._sd = self.road.project_many(np.stack([arr.x, arr.y], axis=1), stride=16 if self.city is None else 8)
            self._sd_of = tr
        return self._sd

    def _vtype(self, type_id: str) -> VehicleType:
        """A vType by id: the spec's additional file, else (a city demand's own types) asked of SUMO once."""
        vt = self.vtypes.get(type_id)
        if vt is None:
            length, width, vclass = self._require_sim().vtype_size(type_id)
            vt = self.vtypes[type_id] = VehicleType(type_id, vclass, length, width, 0.0)
        return vt

    def _heading_error(self) -> float:
        return (self._psi - float(self.road.heading[self._idx]) + math.pi) % (2 * math.pi) - math.pi

    def _read_traffic(self) -> Traffic:
        ctx = self._require_sim().context()
        ctx.pop(EGO_ID, None)
        ids = list(ctx)
        if ids != self._static_ids:  # per-vehicle static data, rebuilt only when the set changes
            types = [self._vtype(base_type(v[0x4F])) for v in ctx.values()]  # sizes are the type's
            self._static_ids = ids
            self._static = ([vt.length for vt in types], [vt.width for vt in types], [vt.vclass for vt in types])
        length, width, vclass = self._static
        vals = list(ctx.values())
        heading = [math.radians(90.0 - v[0x43]) for v in vals]
        x, y = [], []
        cos, sin = math.cos, math.sin
        for v, ln, h in zip(vals, length, heading):
            fx, fy = v[0x42]  # SUMO's position is the front bumper
            x.append(fx - 0.5 * ln * cos(h))
            y.append(fy - 0.5 * ln * sin(h))
        return Traffic.adopt(ids, x, y, heading, [v[0x40] for v in vals], length, width, [v[0x52] for v in vals],
                             vclass)

    def layout(self) -> dict[str, Any]:
        """What a rollout of this env's ego must know (hiril.gate.intention.EnvLayout.from_dict): the
        observation kind and layout, the step length and the ego's vehicle model. The sim worker sends
        it in its step-0 scene (``scene["env"]``); the embedded trainer and the review page read it here."""
        return {"obs": "bev" if self._bev is not None else "kinematic", "k_nearest": self.cfg.k_nearest,
                "obs_gaps": self.cfg.obs_gaps, "obs_slots": self.cfg.obs_slots, "step_length": self.cfg.step_length,
                "vehicle": asdict(self.model)}

    def _collision_partner(self, sim: SumoSim) -> str | None:
        sumo = sim.ego_collision_partners()
        if sumo:
            return sumo[0]
        k = first_overlap(self._x, self._y, self._psi, self.model.length, self.model.width, self._traffic)
        return None if k is None else self._traffic.ids[k]

    def _observe(self) -> np.ndarray:
        if self._bev is not None:
            if self.city is not None:
                return self._bev.city(self._x, self._y, self._psi, self._v, self._goal_s, self._traffic,
                                      signal_states(self.city, self._require_sim().signal_state, self._s))
            return self._bev(self._x, self._y, self._psi, self._v, self._goal_s, self._traffic)
        if self.city is not None:
            sd = self._traffic_sd()
            return city_obs(self.city, self._x, self._y, self._psi, self._v, self._steer, self._accel_cmd, self._s,
                            self._d, self._heading_error(), self._goal_s, self.spec_.goal_distance_m, self._traffic,
                            sd, self._city_state["signal_state"], self.model.max_speed, self.model.max_steer,
                            self.model.length, self.model.width)
        ego = EgoFrame(self._x, self._y, self._psi, self._v, self._steer, self._accel_cmd, self._s, self._d,
                       self._lane_offset(), self._heading_error(), self._goal_s)
        return kinematic_obs(ego, self._traffic, self.road, self.cfg.k_nearest, self.model.max_speed,
                             self.model.max_steer, self.spec_.goal_distance_m, self.cfg.obs_gaps,
                             self.model.length, self.model.width, self.cfg.obs_slots)

    # ------------------------------------------------------------------ scene / render / close
    def scene(self) -> Scene:
        """Privileged snapshot for scripted drivers and consoles (hiril.env.scene.Scene)."""
        if not self._reset_done:
            raise RuntimeError("call reset() before scene()")
        tr = self._traffic
        arr = tr.arrays()
        s_o, d_o = self._traffic_sd()
        dist2 = (arr.x - self._x) ** 2 + (arr.y - self._y) ** 2
        others = [VehicleState(id=tr.ids[k], x=tr.x[k], y=tr.y[k], heading=tr.heading[k], speed=float(tr.speed[k]),
                               length=tr.length[k], width=tr.width[k], lane_index=int(tr.lane[k]), vclass=tr.vclass[k],
                               s=float(s_o[k]), d=float(d_o[k]))
                  for k in np.argsort(dist2, kind="stable").tolist()]
        lane = self.road.lane_of(self._d) if self.city is None else self._city_state["column"]
        ego = EgoState(x=self._x, y=self._y, heading=self._psi, speed=self._v, length=self.model.length,
                       width=self.model.width, lateral_offset=self._lane_offset(), lane_index=lane,
                       distance_along_route=self._s, steer=self._steer, d=self._d, heading_error=self._heading_error())
        extra: dict[str, Any] = {}
        if self.city is not None:
            st = self._city_state
            sig = st["signal"]
            extra = {"city_road": self._city_road_extra(), "city": {
                "segment": st["segment"], "column": st["column"],
                "signal": None if sig is None else {"tls": sig.tls, "link": sig.link, "stop_s": sig.stop_s,
                                                    "state": st["signal_state"], "junction": sig.segment},
                "red_lights_run": self._red_runs,
                # every route signal near the ego, [tls, link, state] (the console draws them)
                "signals": [[t, k, c] for (t, k), c in signal_states(self.city, self._require_sim().signal_state,
                                                                      self._s).items()]}}
        return Scene(t=self._t_step * self.cfg.step_length, step=self._t_step, scenario=self.spec_.name, ego=ego,
                     others=others, road=self._road_info_cached(), goal_distance=self._goal_s - self._s,
                     distance_travelled=self._s - self._start_s, dt=self.cfg.step_length, extra=extra)

    def _city_road_extra(self) -> dict[str, Any]:
        if self._city_extra is None:
            assert self.city is not None
            self._city_extra = static_extra(self.city, 0.0, self.road.length)
        return self._city_extra

    def _road_info_cached(self) -> RoadInfo:
        if self._road_info is None and self.city is not None:
            self._road_info = city_road_info(self.city, self._start_s, self._goal_s)
        if self._road_info is None:
            r = self.road
            lo, hi = max(self._start_s - 20.0, 0.0), min(self._goal_s + 40.0, r.length)

            def poly(d: float) -> list[list[float]]:
                return np.round(r.polyline(d, lo, hi)[::4], 3).tolist()  # 2 m spacing

            gx0, gy0, _ = r.point_at(self._goal_s, -r.half_width)
            gx1, gy1, _ = r.point_at(self._goal_s, r.half_width)
            self._road_info = RoadInfo(
                num_lanes=r.num_lanes, lane_width=r.lane_width, lane_widths=[r.lane_width] * r.num_lanes,
                lane_centres=[poly(r.lane_offset(i)) for i in range(r.num_lanes)],
                lane_offsets=[r.lane_offset(i) for i in range(r.num_lanes)],
                left_edge=poly(r.half_width), right_edge=poly(-r.half_width),
                centre=np.round(r.centre, 3).tolist(), centre_spacing=float(r.s[1]),
                goal_line=[[gx0, gy0], [gx1, gy1]], goal_s=self._goal_s, start_s=self._start_s)
        return self._road_info

    def render(self) -> np.ndarray | None:
        """Top-down (H, W, 3) uint8 image of the route section (render_mode "rgb_array"), else None."""
        if self.render_mode != "rgb_array":
            return None
        tr = self._traffic
        boxes = [(tr.x[k], tr.y[k], tr.heading[k], tr.length[k], tr.width[k],
                  VCLASS_COLOURS.get(tr.vclass[k], (200, 200, 200))) for k in range(len(tr))]
        boxes.append((self._x, self._y, self._psi, self.model.length, self.model.width, EGO_COLOUR))
        if self.city is None:
            return self.renderer.draw(boxes)
        return self.renderer.draw(boxes, signal_states(self.city, self._require_sim().signal_state, self._s,
                                                       behind_m=1e9, ahead_m=1e9))

    @property
    def renderer(self) -> TopDownRenderer:
        """The top-down renderer (built on first use; its section is fixed by the first episode's goal)."""
        if not self._reset_done:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            spec = self.spec_
            raster = self._bev.raster if self._bev is not None else self._build_raster()
            lo = max(spec.ego.s[0] - 15.0, 0.0)
            hi = min(spec.ego.s[1] + spec.goal_distance_m + 15.0, self.road.length)
            if self.city is not None:  # the route from its start to past the goal, and the streets around it
                lo, hi = 0.0, min(spec.ego.s[1] + spec.goal_distance_m + 30.0, self.road.length)
            margin = 6.0 if self.city is None else 30.0  # city: the streets around the route too
            self._renderer = TopDownRenderer(self.road, raster, lo, hi, self._goal_s, margin_m=margin)
        return self._renderer

    def close(self) -> None:
        if self._sim is not None:
            self._sim.close()
            self._sim = None
        super().close()

    def __del__(self) -> None:  # free the libsumo slot / stop the sumo child if the user forgot close()
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
