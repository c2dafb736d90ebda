"""What the agent sees of the kinematic observation while it trains (not in the paper).

Two options, both off in evaluation and for the operator (who drives on the privileged
scene): ``sensor_range`` hides, per episode, the vehicles farther than R ~ U[lo, hi] m
(S0 always fills the same vehicle blocks, so without it an empty block, e.g. on S1's empty
road, is new to the policy); ``obs_noise`` adds N(0, sigma^2) to every feature, clipped
to the observation space. Why and what each did: docs/hiril.md, "Generalisation from S0".
The embedded trainer (hiril.train) and the simulator service (hiril.sim) both apply it,
so a distributed run trains on the same view as an embedded one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hiril.env.city import CITY_OBS_SIZE, EXTRA_BLOCKS
from hiril.env.observation import EGO_FEATURES, LANE_ROLES, VEHICLE_FEATURES

__all__ = ["TrainingView", "ViewConfig", "check_view_options", "episode_seed"]


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode ``episode`` of a run seeded ``seed``: the env's reset
    and the view's draws (hiril.train and every hiril.sim worker use this one rule)."""
    return seed * 100_003 + episode

_STREAM = 0x0B5  # seeds the view's generator apart from every other draw


def check_view_options(sensor_range: tuple[float, float] | None, obs_noise: float) -> None:
    """ValueError naming the option when a value is unusable."""
    if not obs_noise >= 0:
        raise ValueError(f"obs_noise must be >= 0 (a std; 0 = off), got {obs_noise}")
    if sensor_range is not None:
        if len(sensor_range) != 2:
            raise ValueError(f"sensor_range must be (lo, hi) metres, got {sensor_range}")
        lo, hi = sensor_range
        if not (0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(f"sensor_range must be (lo, hi) metres with 0 <= lo <= hi, got {sensor_range}")


@dataclass(frozen=True)
class ViewConfig:
    """The training view's options (hiril.train and hiril.sim nest this class)."""

    sensor_range: tuple[float, float] | None = (0.0, 60.0)
    """Each training episode draws a sensing range R ~ U[lo, hi] m and hides the vehicles whose gap
    to the ego exceeds R from the agent (their slots read as absent, as the env encodes missing
    vehicles), so that it also learns from views with fewer vehicles than S0's seven: without it
    a policy trained on S0, which always shows six, stopped on S1's empty road. The nearest
    vehicles, the dangerous ones, stay visible; the operator and every evaluation see
    everything. Kinematic obs only (not used with --obs bev). --sensor-range None = off, as in
    the paper."""
    obs_noise: float = 0.0
    """Std of Gaussian noise added to every observation the agent sees while training (then
    clipped to the observation space): a robustness regulariser. The operator (it reads the
    scene), the periodic eval and hiril.evaluate see clean observations. 0 = off, as in the paper."""

    def __post_init__(self) -> None:
        if self.sensor_range is not None:
            object.__setattr__(self, "sensor_range", tuple(self.sensor_range))
        check_view_options(self.sensor_range, self.obs_noise)


class TrainingView:
    """obs -> the training view. :meth:`reset` at every episode start, then call it on each observation.

    ``kinematic`` False (BEV observations) turns the sensing range off (it needs vehicle slots);
    the noise still applies. ``seed`` seeds the generator: ``[seed, 0x0B5]``."""

    def __init__(self, sensor_range: tuple[float, float] | None, obs_noise: float, seed: int | list[int],
                 low: np.ndarray | float = -np.inf, high: np.ndarray | float = np.inf, kinematic: bool = True) -> None:
        check_view_options(sensor_range, obs_noise)
        self.sensor_range = sensor_range if kinematic else None
        self.obs_noise = float(obs_noise)
        self.low, self.high = low, high
        self.rng = np.random.default_rng([*np.atleast_1d(seed).tolist(), _STREAM])
        self.range_m = math.inf  # this episode's sensing range

    @property
    def active(self) -> bool:
        """False when the view is the observation itself."""
        return self.sensor_range is not None or self.obs_noise > 0

    def reset(self, seed: int | None = None) -> float:
        """A new episode: draws its sensing range (inf when off); ``seed`` re-seeds the generator
        first (the simulator service does, per episode, so that a restarted worker repeats it)."""
        if seed is not None:
            self.rng = np.random.default_rng([int(seed), _STREAM])
        if self.sensor_range is not None:
            self.range_m = float(self.rng.uniform(*self.sensor_range))
        return self.range_m

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.sensor_range is not None:
            obs = obs.copy()
            # the vehicle blocks: the rest of the paper's observation; in the city one ("city-v1"), the
            # lane-role and crossing-traffic blocks before its signal and junction features
            end = EGO_FEATURES + VEHICLE_FEATURES * (len(LANE_ROLES) + EXTRA_BLOCKS) \
                if obs.shape[-1] == CITY_OBS_SIZE else obs.shape[-1]
            slots = obs[EGO_FEATURES:end].reshape(-1, VEHICLE_FEATURES)  # [present, gx/30, gy/30, ...]
            far = np.hypot(slots[:, 1], slots[:, 2]) * 30.0 > self.range_m
            slots[far & (slots[:, 0] > 0.5)] = 0.0  # absent, exactly as the env writes a missing vehicle
        if self.obs_noise <= 0:
            return obs
        noisy = obs + self.rng.normal(0.0, self.obs_noise, obs.shape)
        return np.clip(noisy, self.low, self.high).astype(obs.dtype)
