"""Simulated humans built on the expert driver (paper §6.3, "non-stationary human guidance").

* ``expert``    the privileged scripted driver (hiril.operators.expert), the paper's
                "stationary" operator with professional proficiency;
* ``erroneous`` an expert with occasional errors: the paper replaces 1/4 of the human
                demonstration data with random actions. A station cannot edit the learner's
                buffer, so the model does the equivalent at the source: each step it is in
                control it outputs a uniform random action with probability 1/4. What it
                executes and what is recorded as a_H are the same action, so no transition
                is mislabelled and the buffer holds the same 25% random demonstrations;
* ``novice``    "no prior practice": an expert with a documented human-factors model —
                a reaction delay at the start of every takeover (it keeps coasting with the
                wheel straight for ``reaction_s``), over-steering (steer gain > 1, i.e. too
                short a look-ahead), late braking (a shorter time headway and a harder,
                later brake), and hand noise on the wheel. It is measurably worse than the
                expert and still far safer than a random policy (docs/results/operators.md);
* ``random``    uniform random actions (the floor every learning test must beat).

:class:`DangerMonitor` is the operator's *own* judgement of when to intervene (IARL, §6.1):
a person watching the car grabs the wheel when a collision is imminent or the car leaves
its lane, independent of the learner's risk score.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from hiril.env.scene import Scene
from hiril.operators.base import Operator
from hiril.operators.expert import ExpertConfig, ExpertDriver, LateralConfig, LongitudinalConfig, neighbours

__all__ = [
    "ErroneousOperator", "NoviceConfig", "NoviceOperator", "RandomOperator", "DangerConfig", "DangerMonitor",
    "OPERATORS", "make_operator",
]


class RandomOperator:
    """Uniform random actions in [-1, 1]^2."""

    name = "random"

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, scene: Scene) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)


class ErroneousOperator:
    """Expert whose action is replaced by a uniform random one with probability ``error_rate``."""

    name = "erroneous"

    def __init__(self, error_rate: float = 0.25, seed: int | None = None, expert: ExpertDriver | None = None) -> None:
        if not 0.0 <= error_rate <= 1.0:
            raise ValueError(f"error_rate must be in [0, 1], got {error_rate}")
        self.error_rate = error_rate
        self.expert = expert or ExpertDriver()
        self.rng = np.random.default_rng(seed)
        self.errors = 0  # random actions emitted (for reports)

    def reset(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, scene: Scene) -> np.ndarray:
        a = self.expert.act(scene)  # keep the expert's state (target lane) in step
        if self.rng.random() < self.error_rate:
            self.errors += 1
            return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        return a


@dataclass(frozen=True)
class NoviceConfig:
    """The novice's human-factors model (defaults: a driver with no practice on this rig)."""

    reaction_s: float = 0.6
    """Reaction delay at the start of each takeover (s): the car coasts, wheel straight."""
    steer_gain: float = 3.0
    """Over-steering: the expert's steer command times this (clipped to [-1, 1])."""
    lookahead_scale: float = 0.5
    """Shorter look-ahead than the expert's (fraction), another source of over-steering."""
    time_headway_s: float = 0.8
    """Follows closer than the expert's 1.2 s (late braking)."""
    comfort_decel: float = 4.0
    """Brakes later and harder than the expert's 3 m/s^2."""
    steer_noise: float = 0.15
    """Std of the hand noise on the steer command (normalised units), AR(1)-correlated."""
    noise_corr: float = 0.9
    """AR(1) coefficient of the hand noise per step (a slow wobble, not white jitter)."""
    perception_delay_s: float = 0.2
    """Acts on what it saw this long ago (s): with over-steering this makes it weave."""

    def __post_init__(self) -> None:
        if self.reaction_s < 0 or self.steer_gain <= 0 or not 0 < self.lookahead_scale <= 1:
            raise ValueError("NoviceConfig: reaction_s >= 0, steer_gain > 0, 0 < lookahead_scale <= 1 required")
        if self.time_headway_s <= 0 or self.comfort_decel <= 0 or self.steer_noise < 0:
            raise ValueError("NoviceConfig: time_headway_s > 0, comfort_decel > 0, steer_noise >= 0 required")
        if not 0 <= self.noise_corr < 1 or self.perception_delay_s < 0:
            raise ValueError("NoviceConfig: 0 <= noise_corr < 1 and perception_delay_s >= 0 required")


class NoviceOperator:
    """An inexperienced driver: reaction delay, over-steering, late braking, hand noise."""

    name = "novice"

    def __init__(self, config: NoviceConfig = NoviceConfig(), seed: int | None = None) -> None:
        self.config = config
        base = ExpertConfig()
        lat = LateralConfig(base.lateral.lookahead_base_m * config.lookahead_scale,
                            base.lateral.lookahead_gain_s * config.lookahead_scale)
        lon: LongitudinalConfig = replace(base.longitudinal, time_headway=config.time_headway_s,
                                          comfort_decel=config.comfort_decel)
        self.expert = ExpertDriver(replace(base, lateral=lat, longitudinal=lon))
        self.rng = np.random.default_rng(seed)
        self._last_t = self._onset_t = -math.inf
        self._seen: deque[Scene] = deque()
        self._noise = 0.0

    def reset(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._last_t = self._onset_t = -math.inf
        self._seen.clear()
        self._noise = 0.0

    def act(self, scene: Scene) -> np.ndarray:
        c = self.config
        # A gap in the calls (or a new episode) means a new takeover: the reaction clock restarts
        # and the novice has not been watching the road before it.
        if not (0.0 < scene.t - self._last_t <= 1.5 * scene.dt):
            self._onset_t = scene.t
            self._seen.clear()
        self._last_t = scene.t
        self._seen.append(scene)
        while len(self._seen) > 1 and scene.t - self._seen[1].t >= c.perception_delay_s - 1e-9:
            self._seen.popleft()
        a = self.expert.act(self._seen[0])  # perception delay
        if scene.t - self._onset_t < c.reaction_s:
            return np.zeros(2, dtype=np.float32)  # still reacting: hands off, feet off
        self._noise = (c.noise_corr * self._noise
                       + math.sqrt(1 - c.noise_corr**2) * c.steer_noise * self.rng.standard_normal())
        steer = a[0] * c.steer_gain + self._noise
        return np.array([np.clip(steer, -1.0, 1.0), a[1]], dtype=np.float32)


@dataclass(frozen=True)
class DangerConfig:
    """When a watching operator grabs the wheel (IARL's human judgement)."""

    ttc_s: float = 2.0
    """Intervene when the time to collision with the leader in the ego's lane is below this (s)."""
    min_gap_m: float = 2.0
    """...or the bumper gap to that leader is below this (m)."""
    lane_margin_m: float = 0.4
    """...or the ego's edge is closer than this to the road edge (m)."""
    heading_error_rad: float = 0.35
    """...or the ego points this far off the road direction (rad)."""
    release_s: float = 1.0
    """Once in control, the operator keeps it at least this long (s)."""


@dataclass
class DangerMonitor:
    """Decides from the scene whether the operator intervenes (IARL); pure except its hold timer."""

    config: DangerConfig = field(default_factory=DangerConfig)
    _since: float = -math.inf

    def reset(self) -> None:
        self._since = -math.inf

    def danger(self, scene: Scene) -> bool:
        c, ego, road = self.config, scene.ego, scene.road
        lead, _ = neighbours(scene, road.lane_offsets[min(ego.lane_index, road.num_lanes - 1)])
        if lead is not None:
            gap, veh = lead
            closing = ego.speed - veh.speed
            if gap < c.min_gap_m or (closing > 0 and gap / closing < c.ttc_s):
                return True
        half_road = 0.5 * road.lane_width * road.num_lanes
        if half_road - (abs(ego.d) + 0.5 * ego.width) < c.lane_margin_m:
            return True
        return abs(ego.heading_error) > c.heading_error_rad

    def wants_control(self, scene: Scene) -> bool:
        """True while danger persists, and for ``release_s`` after it was last seen."""
        if self.danger(scene):
            self._since = scene.t
            return True
        return scene.t - self._since < self.config.release_s


OPERATORS = ("expert", "erroneous", "novice", "random")


def make_operator(name: str, seed: int | None = None) -> Operator:
    """Build a simulated operator by name (one of ``OPERATORS``)."""
    if name == "expert":
        return ExpertDriver()
    if name == "erroneous":
        return ErroneousOperator(seed=seed)
    if name == "novice":
        return NoviceOperator(seed=seed)
    if name == "random":
        return RandomOperator(seed=seed)
    raise ValueError(f"unknown operator {name!r}; choose one of {OPERATORS}")
