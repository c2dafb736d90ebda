"""The agent's intention: a_RL rolled forward ~2 s for the operator's view (docs/console.md).

Beside the per-step decision (hiril.gate.decision is untouched, and none of its random draws
are used), the gate rolls the policy forward from the state it just scored, for the workers an
operator watches or holds, and the console draws the path coloured by DU. Pure: NumPy, the
env's own bicycle model (:func:`hiril.env.kinematics.bicycle_step`) and observation function
(:func:`hiril.env.observation.kinematic_obs`) on the episode's road, rebuilt from the RoadInfo
that the worker's step-0 scene carries.

The intention holds under these assumptions (the page and docs/console.md say so):

* the ego starts from the state the policy sees: speed, steer, lateral offset d, heading error
  and the remaining goal distance of its observation, placed on the road (with the default
  noise-free view this is the ego's true pose to float32 precision);
* the first action is the gate's proposal a_RL of this step (exploration noise included: the
  action the gate would execute); later ones are the greedy pi(s_k), re-evaluated every
  ``every`` env steps and held in between (zero-order hold, as the env holds an action for a
  step); the ego moves by the env's bicycle model at the env's step length;
* the other vehicles are those the policy sees now (its view: hidden vehicles stay hidden, none
  appear), each keeping its lateral offset and heading relative to the road (the traffic keeps its
  lane) and, by default, its speed along the road: constant velocity in the road's frame (on a
  straight road: constant velocity). The look-ahead can instead roll them by IDM
  (:class:`IdmTraffic`, ``traffic="idm"``): each follows the nearest rolled vehicle ahead in its
  lane, or the rolled ego, with its vType's parameters, as SUMO drives them;
* the rollout ends early where the env would end the episode by position: off the road or past
  the goal line. Collisions are predicted only where asked (``collisions=True``: the look-ahead
  takeover of :class:`Lookahead`, issue 21): the ego's box against each rolled vehicle's, the env's
  own geometric test (:func:`hiril.env.collision.first_overlap`); the console's view does not ask
  (DU rising along the path is its warning).

Only kinematic observations can be rolled (a BEV raster cannot be rebuilt from a pose); the
DU along the path needs the agent's NumPy critic mirror (hiril.nets.fast, HiRIL).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hiril.env.collision import first_overlap
from hiril.env.kinematics import VehicleModel, bicycle_step
from hiril.env.observation import (
    EGO_FEATURES,
    LANE_ROLES,
    SLOT_ORDERS,
    VEHICLE_FEATURES,
    EgoFrame,
    Traffic,
    kinematic_obs,
    kinematic_size,
)
from hiril.env.road import Road
from hiril.risk import DUMode, du_numpy

log = logging.getLogger(__name__)

__all__ = ["EnvLayout", "Rollout", "road_from_info", "ego_from_obs", "traffic_from_obs", "predict_traffic",
           "roll_policy", "du_indices", "IntentionModel", "IntentionPlanner", "Intended", "fast_du_scorer", "ENDS",
           "Lookahead", "IdmTraffic", "TRAFFIC_MODELS"]

ENDS = ("horizon", "off_road", "goal", "collision")
"""Why a rollout stopped: its full horizon, the ego left the road (or the route), it crossed the goal line,
its box met a rolled vehicle's (only when collisions are asked for)."""

_ROLE_LANE = (0, 0, 1, 1, -1, -1)  # lane relative to the ego's of each "lanes" block (hiril.env.observation)
ALONGSIDE_SHARE = 0.5
"""Where a vehicle alongside (bumper gap 0 along the road) in a "lanes" block is put: its centre
this share of the way from the ego's centre to where the bodies would part, i.e. at
``ALONGSIDE_SHARE * (L_ego + L_other) / 2`` ahead of the ego's centre in an "ahead" block, behind
in a "behind" one (the observation ranks by the sign of the centres' offset). The gap of 0 hides
where in that range it is; the middle is the guess least likely to flip its block in a rollout.
Near the ego's centre (a share near 0), the first few centimetres of relative motion move it to the
other block of its lane, a layout the policy never saw with that vehicle there, and a greedy policy
can swerve at it in the rollout: false look-ahead alarms (docs/results/s0-lookahead)."""


@dataclass(frozen=True)
class EnvLayout:
    """What the rollout must know of a worker's env: the observation layout and the ego model.

    A sim worker sends it in its step-0 scene (``scene["env"]``, hiril.sim.worker): the dict of
    :meth:`hiril.env.DriveEnv.layout`."""

    k_nearest: int
    gaps: bool
    slots: str
    step_length: float
    """s per env step."""
    vehicle: VehicleModel

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EnvLayout:
        """From ``scene["env"]``; ValueError naming what is wrong or missing."""
        try:
            if d["obs"] != "kinematic":
                raise ValueError(f"the intention rolls kinematic observations only, this worker's are {d['obs']!r}")
            lay = cls(k_nearest=int(d["k_nearest"]), gaps=bool(d["obs_gaps"]), slots=str(d["obs_slots"]),
                      step_length=float(d["step_length"]), vehicle=VehicleModel(**d["vehicle"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"scene['env'] is not an env layout: {exc!r}") from None
        if lay.slots not in SLOT_ORDERS or lay.k_nearest < 0 or not 0 < lay.step_length <= 1:
            raise ValueError(f"scene['env'] has an unusable layout: {lay}")
        if lay.slots == "lanes" and lay.k_nearest != len(LANE_ROLES):
            raise ValueError(f"scene['env']: obs_slots 'lanes' has {len(LANE_ROLES)} blocks, got k_nearest "
                             f"{lay.k_nearest}")
        return lay


def road_from_info(info: Mapping[str, Any]) -> Road:
    """A :class:`hiril.env.road.Road` from a scene's RoadInfo dict: its centre line sampled every
    ``centre_spacing`` m (the env's own samples, rounded to mm), tangents as hiril.env.road.load_road
    computes them. ValueError when the dict cannot be a road."""
    try:
        centre = np.asarray(info["centre"], dtype=np.float64)
        spacing, lanes, width = float(info["centre_spacing"]), int(info["num_lanes"]), float(info["lane_width"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"not a RoadInfo dict: {exc!r}") from None
    if centre.ndim != 2 or centre.shape[1] != 2 or len(centre) < 2 or not np.isfinite(centre).all():
        raise ValueError(f"RoadInfo centre must be >= 2 finite [x, y] points, got shape {centre.shape}")
    if not (spacing > 0 and lanes >= 1 and width > 0):
        raise ValueError(f"RoadInfo needs centre_spacing > 0, num_lanes >= 1, lane_width > 0: "
                         f"{spacing}, {lanes}, {width}")
    grad = np.gradient(centre, axis=0)
    norm = np.linalg.norm(grad, axis=1, keepdims=True)
    if not (norm > 0).all():
        raise ValueError("RoadInfo centre has repeated points")
    tangent = grad / norm
    s = np.arange(len(centre)) * spacing
    points = [tuple(p) for p in np.concatenate([centre, tangent], axis=1).tolist()]
    return Road(centre=centre, tangent=tangent, heading=np.arctan2(tangent[:, 1], tangent[:, 0]), s=s,
                num_lanes=lanes, lane_width=width, length=float(s[-1]), points=points)


@dataclass
class EgoPose:
    """The ego as the rollout moves it (world frame, SI units; ``idx`` = nearest road sample)."""

    x: float
    y: float
    psi: float
    v: float
    steer_cmd: float
    """Last normalised steer command (the observation's [1] = steer angle / max_steer)."""
    accel_cmd: float
    s: float
    d: float
    idx: int


def _sample(road: Road, s: float) -> int:
    """Index of the road sample nearest to route coordinate ``s`` (Road.point_at's rule)."""
    return min(max(int(round(s / road.s[1])), 0), len(road.s) - 1)


def _point(road: Road, s: float, d: float) -> tuple[float, float, int]:
    """Road.point_at on the Python floats of ``road.points`` (NumPy scalar lookups cost ~10x more)."""
    i = _sample(road, s)
    cx, cy, tx, ty = road.points[i]
    ds = s - i * float(road.s[1])
    return cx + ds * tx - d * ty, cy + ds * ty + d * tx, i


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def ego_from_obs(obs: np.ndarray, road: Road, lay: EnvLayout, goal_s: float, goal_distance: float,
                 headings: list[float] | None = None) -> EgoPose:
    """The ego state a kinematic observation [12 + 9 K] encodes, placed on ``road``: speed [0],
    steer [1], d [3], heading error [4], remaining goal distance [5] (hiril.env.observation).
    ``headings``: ``road.heading.tolist()``, when the caller keeps it."""
    o = np.asarray(obs[:EGO_FEATURES], dtype=np.float64).tolist()
    s = goal_s - o[5] * goal_distance
    d = o[3] * road.half_width
    x, y, idx = _point(road, s, d)
    h = headings[idx] if headings is not None else float(road.heading[idx])
    return EgoPose(x=x, y=y, psi=_wrap(h + o[4] * 0.5), v=o[0] * lay.vehicle.max_speed, steer_cmd=o[1],
                   accel_cmd=o[11], s=s, d=d, idx=idx)


@dataclass(frozen=True)
class Vehicle:
    """Another vehicle the observation shows, in the road frame: route coordinate ``s`` and lateral
    offset ``d`` of its centre, its heading relative to the road ``err`` (rad), speed (m/s), size (m),
    SUMO lane index."""

    s: float
    d: float
    err: float
    speed: float
    length: float
    width: float
    lane: int


def traffic_from_obs(obs: np.ndarray, ego: EgoPose, road: Road, lay: EnvLayout,
                     headings: list[float] | None = None) -> list[Vehicle]:
    """Invert the vehicle blocks of ``obs`` (present, gx/30, gy/30, dvx/10, dvy/10, cos, sin, l/10, w/3
    in the ego frame) and place them on the road. A bumper gap of 0 (bodies overlapping along that
    axis) is taken as a centre offset of 0, except with ``slots="lanes"``: sideways the vehicle then
    sits on its lane's centre line, and along the road (alongside) it sits ahead of or behind the
    ego's centre as its block says, by :data:`ALONGSIDE_SHARE` of the bodies' overlap range. Lanes
    come from the block's role with ``slots="lanes"``, else from the centre's d."""
    heads = headings if headings is not None else road.heading.tolist()
    c, sn = math.cos(ego.psi), math.sin(ego.psi)
    err_ego = _wrap(ego.psi - heads[ego.idx])
    ce, se = math.cos(err_ego), math.sin(err_ego)
    spacing, hl, hw = float(road.s[1]), 0.5 * lay.vehicle.length, 0.5 * lay.vehicle.width
    ego_lane = road.lane_of(ego.d)
    blocks = np.asarray(obs[EGO_FEATURES:EGO_FEATURES + VEHICLE_FEATURES * lay.k_nearest], dtype=np.float64)
    out = []
    for j, b in enumerate(blocks.reshape(-1, VEHICLE_FEATURES).tolist()):
        if b[0] <= 0.5:
            continue
        length, width, fwd, left = b[7] * 10.0, b[8] * 3.0, b[1] * 30.0, b[2] * 30.0
        if lay.gaps:  # gap -> centre offset: add back half of both bodies where there is a gap
            if fwd != 0:
                fwd = math.copysign(abs(fwd) + hl + 0.5 * length, fwd)
            elif lay.slots == "lanes":  # alongside: its block says on which side of the ego's centre it is
                fwd = ALONGSIDE_SHARE * (hl + 0.5 * length)  # (even blocks: ahead) kept in its block
                fwd = fwd if j % 2 == 0 else -fwd
            left = math.copysign(abs(left) + hw + 0.5 * width, left) if left != 0 else 0.0
        x, y = ego.x + c * fwd - sn * left, ego.y + sn * fwd + c * left
        # Start the nearest-sample walk where the offset lands along the road: a few samples to go.
        hint = min(max(ego.idx + int(round((ce * fwd - se * left) / spacing)), 0), len(heads) - 1)
        s, d, i = road.project(x, y, hint)
        vx, vy = b[3] * 10.0 + ego.v, b[4] * 10.0  # its velocity in the ego frame
        lane = ego_lane + _ROLE_LANE[j] if lay.slots == "lanes" else road.lane_of(d)
        if lay.gaps and lay.slots == "lanes" and left == 0.0:  # side by side: somewhere across its lane,
            d = road.lane_offset(lane)  # whose centre is a better guess than the ego's axis (on a curve)
        out.append(Vehicle(s=s, d=d, err=_wrap(ego.psi + math.atan2(b[6], b[5]) - heads[i]),
                           speed=math.hypot(vx, vy), length=length, width=width, lane=lane))
    return out


def predict_traffic(vehicles: list[Vehicle], road: Road, t: float, headings: list[float] | None = None) -> Traffic:
    """The vehicles ``t`` s from now, each keeping its speed along the road, its lateral offset d and
    its heading relative to the road (constant velocity in the road's frame), as the env's Traffic."""
    heads = headings if headings is not None else road.heading.tolist()
    return _placed(vehicles, [v.s + v.speed * math.cos(v.err) * t for v in vehicles], [v.speed for v in vehicles],
                   road, heads)


def _placed(vehicles: list[Vehicle], ss: list[float], speeds: list[float], road: Road, heads: list[float]) -> Traffic:
    """``vehicles`` moved to route coordinates ``ss`` at ``speeds``, each at its own lateral offset d
    and heading relative to the road, as the env's Traffic."""
    xs, ys, hs = [], [], []
    points, spacing, last = road.points, float(road.s[1]), len(road.s) - 1
    for v, s in zip(vehicles, ss):  # _point, inlined (this runs at every rolled step of a look-ahead)
        d = v.d
        i = min(max(int(round(s / spacing)), 0), last)
        cx, cy, tx, ty = points[i]
        ds = s - i * spacing
        xs.append(cx + ds * tx - d * ty)
        ys.append(cy + ds * ty + d * tx)
        hs.append(heads[i] + v.err)
    n = len(vehicles)
    return Traffic.adopt([str(k) for k in range(n)], xs, ys, hs, list(speeds),
                         [v.length for v in vehicles], [v.width for v in vehicles], [v.lane for v in vehicles],
                         ["passenger"] * n)


TRAFFIC_MODELS = ("constant", "idm")
"""How a rollout moves the other vehicles: "constant" (velocity in the road's frame, :func:`predict_traffic`)
or "idm" (:class:`IdmTraffic`)."""


class IdmTraffic:
    """The observed vehicles rolled by IDM car following (Treiber et al., 2000), as SUMO drives the
    traffic (hiril/sumo_scenarios/vtypes.add.xml: IDM, no driver imperfection, the traffic keeps its
    lane): each vehicle follows the nearest rolled vehicle ahead in its lane, or the rolled ego when
    the ego's centre is in that lane and ahead of it, with the parameters of the vType its size names
    (:func:`hiril.env.vtypes.nearest_type`).

    IDM: a = a_max (1 - (v / v0)^delta - (s* / gap)^2), s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))
    with gap the bumper-to-bumper distance along the road and dv the closing speed; on a free road
    the last term is 0. a is floored at -emergencyDecel and the step is Euler's, as SUMO's default
    (v' = max(0, v + a dt), then s' = s + v' dt). The desired speed v0 is the vType's maxSpeed, or the
    vehicle's speed now where that is higher (a spec's max_speed_factor gives drivers their own v0,
    which the observation does not show).

    Differences from SUMO that remain: only the vehicles the policy sees are rolled (a hidden leader
    brakes no one), SUMO's IDM integrates its own sub-steps, the ego counts as a leader from the
    lane of its centre (SUMO's lane of the ego), and the parameters are the bundled vTypes' (a spec
    directory of one's own, ``$HIRIL_SCENARIO_DIR``, with other vTypes is not read).

    Called as ``traffic(t, ego_s, ego_d, ego_v)`` at increasing t (multiples of the step length,
    each at most once after the last: a repeat returns the same Traffic), with the rolled ego then."""

    def __init__(self, vehicles: list[Vehicle], road: Road, dt: float, ego_length: float,
                 headings: list[float] | None = None) -> None:
        from hiril.env.vtypes import nearest_type

        self.vehicles, self.road, self.dt, self.ego_half = vehicles, road, float(dt), 0.5 * float(ego_length)
        self.heads = headings if headings is not None else road.heading.tolist()
        self.params = [nearest_type(v.length, v.width) for v in vehicles]
        self.s = [v.s for v in vehicles]
        self.v = [v.speed for v in vehicles]  # each moves along the road at v cos(err), as in predict_traffic
        self.along = [math.cos(v.err) for v in vehicles]
        self.v0 = [max(p.max_speed, v) for p, v in zip(self.params, self.v)]
        self.t, self._last = 0.0, _placed(vehicles, self.s, self.v, road, self.heads)

    def __call__(self, t: float, ego_s: float, ego_d: float, ego_v: float) -> Traffic:
        steps = int(round((t - self.t) / self.dt))
        if steps < 0:
            raise ValueError(f"IdmTraffic rolls forward only: asked for t = {t} after t = {self.t}")
        ego_lane = self.road.lane_of(ego_d) if steps else -1
        for _ in range(steps):
            self._step(ego_s, ego_lane, ego_v)
        if steps:
            self.t = t
            self._last = _placed(self.vehicles, self.s, self.v, self.road, self.heads)
        return self._last

    def _step(self, ego_s: float, ego_lane: int, ego_v: float) -> None:
        vs, ss, dt, n = self.v, self.s, self.dt, len(self.s)
        acc = []
        for i, (veh, p) in enumerate(zip(self.vehicles, self.params)):
            gap, v_lead = math.inf, 0.0
            half = 0.5 * veh.length
            for j in range(n):  # the nearest rolled vehicle ahead in its lane
                if j != i and self.vehicles[j].lane == veh.lane and ss[j] > ss[i]:
                    g = ss[j] - ss[i] - half - 0.5 * self.vehicles[j].length
                    if g < gap:
                        gap, v_lead = g, vs[j]
            if ego_lane == veh.lane and ego_s > ss[i]:  # or the ego
                g = ego_s - ss[i] - half - self.ego_half
                if g < gap:
                    gap, v_lead = g, ego_v
            v = vs[i]
            a = 1.0 - (v / self.v0[i]) ** p.delta
            if gap < math.inf:
                s_star = p.min_gap + max(0.0, v * p.tau + v * (v - v_lead) / (2.0 * math.sqrt(p.accel * p.decel)))
                a -= (s_star / max(gap, 0.01)) ** 2
            acc.append(max(p.accel * a, -p.emergency_decel))
        for i in range(n):  # all at once, from the same state, as SUMO's step
            vs[i] = max(0.0, vs[i] + acc[i] * dt)
            ss[i] += vs[i] * self.along[i] * dt


@dataclass(frozen=True)
class Rollout:
    """A rolled path: points k = 0..n-1 at k env steps ahead (point 0 = now)."""

    xy: np.ndarray  # [n, 2] ego centre, world frame (m)
    heading: np.ndarray  # [n] rad
    speed: np.ndarray  # [n] m/s
    obs: dict[int, np.ndarray]  # point k -> the observation the policy would see there [D], at the decided points
    actions: np.ndarray  # [n - 1, 2] the action driven from point k to k + 1
    end: str  # one of ENDS

    @property
    def decided(self) -> list[int]:
        """The points where an action was decided (0: the gate's proposal), in order."""
        return sorted(self.obs)


Policy = Callable[[np.ndarray], np.ndarray]
"""obs [D] -> action [2] (the greedy pi)."""
TrafficAt = Callable[[float, float, float, float], Traffic]
"""(t s from now, the rolled ego's s, d and speed then) -> the other vehicles then (the ego's state
moves only :class:`IdmTraffic`, whose followers brake for it)."""


def roll_policy(policy: Policy, obs0: np.ndarray, a0: np.ndarray, ego: EgoPose, traffic: TrafficAt,
                road: Road, lay: EnvLayout, goal_s: float, goal_distance: float, steps: int,
                every: int = 1, collisions: bool = False) -> Rollout:
    """Roll ``policy`` ``steps`` env steps from ``ego`` (whose observation is ``obs0``): ``a0`` first,
    then pi(s_k) at every ``every``-th step, held in between; the ego moves by the env's bicycle
    model at the env's step length, and the policy sees :func:`hiril.env.observation.kinematic_obs`
    of the rolled ego among ``traffic(k * dt)``. Stops where the env would end the episode by
    position (off the road or the route, past the goal line), and with ``collisions`` where the
    ego's box overlaps a vehicle of ``traffic`` at that step (the env's geometric test)."""
    if steps < 1 or every < 1:
        raise ValueError(f"steps and every must be >= 1, got {steps}, {every}")
    m, dt, hw, project = lay.vehicle, lay.step_length, road.half_width, road.project
    x, y, psi, v, s, d, idx = ego.x, ego.y, ego.psi, ego.v, ego.s, ego.d, ego.idx
    xy, hd, sp = [(x, y)], [psi], [v]
    seen = {0: np.asarray(obs0, dtype=np.float32)}
    acts: list[tuple[float, float]] = []
    a = np.asarray(a0, dtype=np.float64).tolist()
    end = "horizon"
    for k in range(steps):
        if k % every == 0:  # a decision: the proposal at k = 0, pi(s_k) after
            if k:
                a = np.asarray(policy(seen[k]), dtype=np.float64).tolist()
            steer, accel = min(max(a[0], -1.0), 1.0), min(max(a[1], -1.0), 1.0)
            delta, acc = m.steer_angle(steer), m.acceleration(accel)
        acts.append((steer, accel))
        x, y, psi, v = bicycle_step(x, y, psi, v, delta, acc, dt, m)
        s, d, idx = project(x, y, idx)
        xy.append((x, y))
        hd.append(psi)
        sp.append(v)
        if abs(d) > hw or not 0.0 <= s <= road.length:
            end = "off_road"
            break
        if s >= goal_s:
            end = "goal"
            break
        decide = not ((k + 1) % every or k + 1 == steps)  # a decision at the next point
        if not (collisions or decide):
            continue
        now = traffic((k + 1) * dt, s, d, v)
        if collisions and first_overlap(x, y, psi, m.length, m.width, now) is not None:
            end = "collision"
            break
        if not decide:
            continue
        err = _wrap(psi - float(road.heading[idx]))
        frame = EgoFrame(x, y, psi, v, delta, accel, s, d, d - road.lane_offset(road.lane_of(d)), err, goal_s)
        seen[k + 1] = kinematic_obs(frame, now, road, lay.k_nearest, m.max_speed, m.max_steer,
                                    goal_distance, lay.gaps, m.length, m.width, lay.slots)
    return Rollout(xy=np.asarray(xy), heading=np.asarray(hd), speed=np.asarray(sp), obs=seen,
                   actions=np.asarray(acts, dtype=np.float64).reshape(-1, 2), end=end)


def du_indices(decided: list[int], points: int) -> list[int]:
    """Up to ``points`` rolled points k >= 1 to score DU at, spread evenly over the ``decided`` ones
    (where the policy chose its action: the state-action pairs it would really score)."""
    cand = [k for k in decided if k >= 1]
    if points <= 0 or not cand:
        return []
    if len(cand) <= points:
        return cand
    return sorted({cand[int(round(j * (len(cand) - 1) / (points - 1))) if points > 1 else -1]
                   for j in range(points)})


DUScorer = Callable[..., np.ndarray]
"""(obs [B, D], actions [B, 2][, the agent's FastPolicy]) -> DU [B] >= 0."""


def compiled_du_args(agent: Any, f: Any, rng: np.random.Generator, layers: tuple) -> tuple:
    """The trailing arguments of :func:`hiril.gate.compiled.du` and ``plan`` (taus, the critic's
    ``layers`` = ``f.du_layers()``, the head's eps, the DU mode, sigma_z), with the draws the NumPy
    scorer takes from ``rng``, in its order."""
    from hiril.gate.compiled import DU_MODES

    cfg = agent.config.biqn
    taus = rng.random(cfg.k_tau, dtype=np.float32)
    return (taus, *layers, f.bayes_eps(cfg.k_theta, rng)[-1], DU_MODES.index(DUMode(agent.config.du_mode).value),
            float(cfg.sigma_z))


def fast_du_scorer(agent: Any, rng: np.random.Generator, compiled: bool = False) -> DUScorer | None:
    """DU(s, a) on the agent's NumPy mirror (hiril.nets.fast, Eq. 16-20) with ``rng``'s draws, so
    that the gate's own draws, and with them its decisions, stay as they are; None when the agent
    has no such mirror (hula, td3, iarl, a BEV or torch-only critic). With ``compiled`` (numba
    installed) the same draws go through :func:`hiril.gate.compiled.du` where the critic has the
    layout it computes: the same DU up to float32 rounding in the sums."""
    if getattr(agent, "name", "") != "hiril":
        return None
    fast = agent.fast_policy(1)
    if fast is None or not fast.has_critic:
        return None
    cfg, mode = agent.config.biqn, DUMode(agent.config.du_mode)

    def score(obs: np.ndarray, act: np.ndarray, f: Any = None) -> np.ndarray:
        """DU [B] of obs [B, D], act [B, 2]; ``f``: the agent's current mirror, when the caller holds it."""
        if f is None:
            f = agent.fast_policy(len(obs))  # re-fetched: a weights load may have rebuilt the mirror
        layers = f.du_layers() if compiled else None
        if layers is not None:  # the weights made from the same draws in the kernel
            from hiril.gate.compiled import du

            return du(np.ascontiguousarray(obs, np.float32), np.ascontiguousarray(act, np.float32),
                      *compiled_du_args(agent, f, rng, layers))
        taus = rng.random(cfg.k_tau, dtype=np.float32)
        z = f.critic_z(obs.astype(np.float32), act.astype(np.float32), taus, f.bayes_samples(cfg.k_theta, rng))
        return np.maximum(du_numpy(z.astype(np.float64), mode, float(cfg.sigma_z)), 0.0)

    return score


class IntentionModel:
    """One worker-episode's road and layout, ready to roll (build with :meth:`from_scene`)."""

    def __init__(self, road: Road, lay: EnvLayout, goal_s: float, start_s: float) -> None:
        if not goal_s > start_s:
            raise ValueError(f"goal_s {goal_s} must lie beyond start_s {start_s}")
        self.road, self.lay, self.goal_s, self.goal_distance = road, lay, float(goal_s), float(goal_s - start_s)
        self.headings = road.heading.tolist()
        self._arrays: tuple[np.ndarray, ...] | None = None  # the road for the compiled rollout, built at first use
        self.unrollable: str | None = None
        """Why this episode's observations cannot be rolled, once the look-ahead met one (None: they can)."""

    @classmethod
    def from_scene(cls, road: Mapping[str, Any], env: Mapping[str, Any]) -> IntentionModel:
        """From a step-0 scene's ``road`` and ``env`` entries; ValueError when either is unusable."""
        try:
            goal_s, start_s = float(road["goal_s"]), float(road["start_s"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"RoadInfo lacks goal_s / start_s: {exc!r}") from None
        return cls(road_from_info(road), EnvLayout.from_dict(env), goal_s, start_s)

    def check_obs(self, obs: np.ndarray) -> None:
        want = kinematic_size(self.lay.k_nearest)
        if obs.shape != (want,):
            raise ValueError(f"the layout's observation has {want} values, got shape {obs.shape}")

    def roll(self, policy: Policy, obs0: np.ndarray, a0: np.ndarray, steps: int, every: int,
             collisions: bool = False, traffic_model: str = "constant") -> Rollout:
        """The intention from observation ``obs0`` with first action ``a0`` (see :func:`roll_policy`);
        ``traffic_model`` (:data:`TRAFFIC_MODELS`) moves the other vehicles."""
        if traffic_model not in TRAFFIC_MODELS:
            raise ValueError(f"traffic_model must be one of {TRAFFIC_MODELS}, got {traffic_model!r}")
        self.check_obs(obs0)
        ego = ego_from_obs(obs0, self.road, self.lay, self.goal_s, self.goal_distance, self.headings)
        now = traffic_from_obs(obs0, ego, self.road, self.lay, self.headings)
        if not now:  # nobody in view: nothing to meet (and no traffic to roll)
            empty = Traffic.adopt([], [], [], [], [], [], [], [], [])
            return roll_policy(policy, obs0, a0, ego, lambda t, s, d, v: empty, self.road, self.lay, self.goal_s,
                               self.goal_distance, steps, every, False)
        if traffic_model == "idm":
            traffic: TrafficAt = IdmTraffic(now, self.road, self.lay.step_length, self.lay.vehicle.length,
                                            self.headings)
        else:
            at: dict[float, Traffic] = {}  # t -> the rolled traffic: a decision point's observation and its

            def traffic(t: float, s: float, d: float, v: float) -> Traffic:  # collision test read the same one
                got = at.get(t)
                if got is None:
                    got = at[t] = predict_traffic(now, self.road, t, self.headings)
                return got

        return roll_policy(policy, obs0, a0, ego, traffic, self.road, self.lay, self.goal_s, self.goal_distance,
                           steps, every, collisions)

    def roll_compiled(self, fast: Any, obs0: np.ndarray, a0: np.ndarray, steps: int, every: int) -> Rollout:
        """:meth:`roll` of the actor of ``fast`` (a hiril.nets.fast.FastPolicy), with constant-velocity
        traffic and no collision test, as the console's intention rolls, by the compiled loop
        (:func:`hiril.gate.compiled.roll`, which needs numba): the same Rollout up to float32 rounding
        in the actor's sums (tests/console/test_intention_compiled.py)."""
        from hiril.gate import compiled

        if steps < 1 or every < 1:
            raise ValueError(f"steps and every must be >= 1, got {steps}, {every}")
        self.check_obs(obs0)
        xy, hd, sp, acts, seen, seen_at, code = compiled.roll(*self.kernel_args(obs0, a0, steps, every),
                                                              *fast.actor_layers())
        return Rollout(xy=xy, heading=hd, speed=sp, obs=dict(zip(seen_at.tolist(), seen)), actions=acts,
                       end=ENDS[code - 1])

    def kernel_args(self, obs0: np.ndarray, a0: np.ndarray, steps: int, every: int) -> tuple:
        """The arguments of :func:`hiril.gate.compiled.roll` up to the actor's weights, as plain float /
        int / bool (the types hiril.gate.compiled.warm_up compiled for); the road's part is built once."""
        if self._arrays is None:
            road, lay, m = self.road, self.lay, self.lay.vehicle
            self._arrays = (
                float(lay.step_length), np.array(road.points, dtype=np.float64).reshape(-1, 4),
                np.array(road.heading, np.float64), np.array(road.s, np.float64), float(road.s[1]),
                float(road.length), float(road.half_width), float(road.lane_width), int(road.num_lanes), self.goal_s,
                self.goal_distance, int(lay.k_nearest), bool(lay.gaps), lay.slots == "lanes", float(ALONGSIDE_SHARE),
                float(m.length), float(m.width), float(m.rear_to_cg), float(m.wheelbase), float(m.max_steer),
                float(m.max_accel), float(m.max_brake), float(m.max_speed))
        a = np.asarray(a0, dtype=np.float64).tolist()
        return (np.ascontiguousarray(obs0, np.float32), float(a[0]), float(a[1]), int(steps), int(every), *self._arrays)


class _EpisodeModels:
    """The :class:`IntentionModel` of each worker's current episode, built from its step-0 scene once;
    ``on_refused(worker, episode, why)`` (if given) is called once when an episode cannot be rolled."""

    def __init__(self, on_refused: Callable[[str, int, str], None] | None = None) -> None:
        self._models: dict[str, tuple[int, IntentionModel | None]] = {}
        self.refused: dict[str, str] = {}
        """Worker -> why its current episode cannot be rolled."""
        self._on_refused = on_refused

    def get(self, worker: str, episode: int, road: Mapping[str, Any], env: Mapping[str, Any]) -> IntentionModel | None:
        got = self._models.get(worker)
        if got is not None and got[0] == episode:
            return got[1]
        model = None
        try:
            model = IntentionModel.from_scene(road, env)
            self.refused.pop(worker, None)
        except ValueError as exc:
            self.refused[worker] = str(exc)
            if self._on_refused is not None:
                self._on_refused(worker, episode, str(exc))
        self._models[worker] = (episode, model)
        return model


@dataclass(frozen=True)
class Intended:
    """One intention, ready for the wire (hiril.transport.messages.Intention has the same fields)."""

    path: list[list[float]]
    """[[x, y], ...] m, world frame, point 0 = now, then every ``dt`` s."""
    du: list[float]
    """DU at the points ``du_at`` (0: the gate's DU(s, a_RL) of this step)."""
    du_at: list[int]
    end: str
    every: int
    dt: float


class IntentionPlanner:
    """Rolls the agent's policy for the gate (one per gate; see the module docstring).

    Its DU draws come from its own generator (seeded apart from the agent's), and it calls only
    the agent's side-effect-free NumPy mirror, so computing intentions changes no decision."""

    FAST_CHECK_S = 1.0
    """How long a fetched NumPy mirror is used before the agent is asked again (which checks that no
    parameter was replaced; weights loaded in place are seen at once, through the mirror's views).
    The check costs ~0.1 ms where the gate wakes with cold caches."""

    def __init__(self, agent: Any, steps: int, every: int, du_points: int, seed: int = 0,
                 compiled: bool = True) -> None:
        if steps < 1 or not 1 <= every <= steps or du_points < 0:
            raise ValueError(f"need steps >= 1, 1 <= every <= steps, du_points >= 0; got {steps}, {every}, "
                             f"{du_points}")
        self.agent, self.steps, self.every, self.du_points = agent, steps, every, du_points
        fast = agent.fast_policy(1)
        self.compiled = False
        """Whether the rollout and DU run compiled (hiril.gate.compiled: asked for, numba installed, and
        the agent has a NumPy mirror to take the weights from) or in NumPy and Python."""
        if compiled and fast is not None:  # (numba is imported only then)
            from hiril.gate import compiled as jit

            self.compiled = jit.AVAILABLE
            if self.compiled:  # compile (or load numba's cache) now, not at the first watched step
                trunk = fast.du_layers()
                jit.warm_up(len(fast.actor_layers()[0]), len(trunk[3]) if trunk is not None else 3)
        self.rng = np.random.default_rng([seed, 0x1D7E])
        self.score = fast_du_scorer(agent, self.rng, self.compiled)
        self._fast: Any = None  # the agent's mirror, re-fetched (and so re-checked) at most every FAST_CHECK_S
        self._fast_at = -math.inf
        self._models = _EpisodeModels()
        self.refused = self._models.refused
        """Worker -> why its current episode has no intention (the first reason, for the log)."""

    @property
    def du_rolled(self) -> bool:
        """Whether DU is scored at rolled points (else the whole path carries the current DU)."""
        return self.score is not None and self.du_points > 0

    def _model(self, worker: str, episode: int, road: Mapping[str, Any],
               env: Mapping[str, Any]) -> IntentionModel | None:
        return self._models.get(worker, episode, road, env)

    def plan(self, worker: str, episode: int, road: Mapping[str, Any], env: Mapping[str, Any], obs: np.ndarray,
             a_rl: np.ndarray, du_rl: float) -> Intended | None:
        """The intention of ``worker`` from its observation ``obs`` [D] and this step's proposal
        ``a_rl`` [2] with its DU ``du_rl``; None when it cannot be rolled (``refused`` says why)."""
        now = time.monotonic()
        if self._fast is None or now - self._fast_at >= self.FAST_CHECK_S:
            self._fast, self._fast_at = self.agent.fast_policy(1), now
        fast = self._fast
        if fast is None:
            self.refused[worker] = "the agent has no NumPy actor mirror (hiril.nets.fast: flat obs on the CPU)"
            return None
        model = self._model(worker, episode, road, env)
        if model is None:
            return None
        layers = fast.du_layers() if self.compiled and self.du_rolled else None
        try:
            if layers is not None:  # the whole intention in one compiled call
                return self._plan_compiled(model, fast, layers, obs, a_rl, du_rl)
            if self.compiled:
                r = model.roll_compiled(fast, obs, a_rl, self.steps, self.every)
            else:
                r = model.roll(lambda o: fast.actor(o[None])[0], obs, a_rl, self.steps, self.every)
        except ValueError as exc:
            self.refused[worker] = str(exc)
            return None
        at = [0] + (du_indices(r.decided, self.du_points) if self.score is not None else [])
        du = [max(float(du_rl), 0.0)]
        if len(at) > 1:
            du += self.score(np.stack([r.obs[k] for k in at[1:]]), r.actions[at[1:]], fast).tolist()
        return Intended(path=np.round(r.xy, 3).tolist(), du=du, du_at=at, end=r.end, every=self.every,
                        dt=model.lay.step_length)

    def _plan_compiled(self, model: IntentionModel, fast: Any, layers: tuple, obs: np.ndarray, a_rl: np.ndarray,
                       du_rl: float) -> Intended:
        """:meth:`plan` by :func:`hiril.gate.compiled.plan`: the rollout, the points to score and their DU
        in one call, with the DU draws the NumPy scorer would take from this planner's generator. Fewer
        Python calls matter most where the gate wakes for a step with cold caches (docs/console.md)."""
        from hiril.gate import compiled

        model.check_obs(obs)
        xy, code, at, du = compiled.plan(*model.kernel_args(obs, a_rl, self.steps, self.every), *fast.actor_layers(),
                                         int(self.du_points), *compiled_du_args(self.agent, fast, self.rng, layers))
        return Intended(path=xy.tolist(), du=[max(float(du_rl), 0.0), *du.tolist()],
                        du_at=[0, *at.tolist()], end=ENDS[code - 1], every=self.every, dt=model.lay.step_length)


class Lookahead:
    """The look-ahead takeover (issue 21; ``InterventionConfig.lookahead_steps``): whether the greedy
    policy, rolled from a state with this step's proposal a_RL first (:func:`roll_policy`, the
    intention's model, with ``traffic`` moving the other vehicles: constant velocity in the road's frame,
    or IDM, :class:`IdmTraffic`), drives the ego's box into a
    rolled vehicle's within ``steps`` env steps. :meth:`hiril.gate.decision.Gate.propose` then gives
    the step to the operator although DU is under tau, and keeps it there while a collision is
    predicted (so a takeover is not handed back into the crash the minimum hold ran out before).

    Why: most training collisions of S0's first 100 episodes come a few steps after a takeover handed
    back, with DU(s, a_RL) low (docs/results/s0-lookahead has the counts and what this does). The rollout needs no
    critic, takes no random draw (the greedy policy; decisions stay reproducible) and is the same in
    every runtime: the embedded trainer, the gate and a local worker each roll their own episode's
    model (road and layout of its step-0 scene). Kinematic observations only."""

    def __init__(self, agent: Any, steps: int, every: int, traffic: str = "constant") -> None:
        if steps < 1 or not 1 <= every <= steps:
            raise ValueError(f"the look-ahead needs steps >= 1 and 1 <= every <= steps, got {steps}, {every}")
        if traffic not in TRAFFIC_MODELS:
            raise ValueError(f"the look-ahead's traffic model must be one of {TRAFFIC_MODELS}, got {traffic!r}")
        self.agent, self.steps, self.every, self.traffic = agent, steps, every, traffic
        self._warned: set[str] = set()
        self._models = _EpisodeModels(lambda w, e, why: self._warn(f"worker {w!r}", f"episode {e}: {why}"))
        self.refused = self._models.refused
        """Worker -> why its current episode has no look-ahead (no kinematic layout, ...)."""

    def model(self, worker: str, episode: int, road: Mapping[str, Any],
              env: Mapping[str, Any]) -> IntentionModel | None:
        """The rollout model of ``worker``'s ``episode`` (None, with ``refused[worker]`` saying why and a
        warning logged the first time for that worker, when its scene cannot be rolled)."""
        return self._models.get(worker, episode, road, env)

    def _warn(self, key: str, why: str) -> None:
        """A warning the first time for ``key`` (a worker, or a reason), debug after: a gate serving city
        workers under ``--lookahead-steps auto`` (which it cannot tell from their scenario)
        says so once, not every episode."""
        first = key not in self._warned
        self._warned.add(key)
        log.log(logging.WARNING if first else logging.DEBUG, "no look-ahead for %s, %s%s: Eq. (23) on the risk score "
                "alone there", key, why, " (later ones like it: not logged again)" if first else "")

    def collides(self, model: IntentionModel, obs: np.ndarray, a_rl: np.ndarray) -> bool:
        """Whether the rollout from ``obs`` [D] with ``a_rl`` [2] first ends in a predicted collision. An
        observation of another layout than the model's (a city route's, which the entry points refuse
        at start-up; a gate serving such a worker learns it here) is not looked ahead: a warning
        the first time for that reason (debug after), and False, so that the step goes on by Eq. (23)
        alone instead of failing the gate."""
        def policy(o: np.ndarray) -> np.ndarray:
            return self.agent.act(o[None], explore=False)[0]  # greedy pi(s): no draw, no schedule step

        if model.unrollable is not None:
            return False
        try:
            model.check_obs(obs)
        except ValueError as exc:
            model.unrollable = str(exc)
            self._warn(str(exc), "its observation cannot be rolled")
            return False
        return model.roll(policy, obs, a_rl, self.steps, self.every, collisions=True,
                          traffic_model=self.traffic).end == "collision"
