"""Cross-observation evaluation: a policy trained on one kinematic layout driven in an env of the other.

The paper's kinematic observation ("paper", S0-S5: 12 ego/road features + 6 lane-role vehicle
blocks = 66) is the first 66 entries of the city one ("city-v1", hiril.env.city: the same 12
features measured against the local lanes, the same 6 role blocks, then 2 blocks for vehicles
not along the route and 10 city features). So each can be read as the other, exactly as an env
of the other kind would have given it:

* city-v1 -> paper: the first 66 entries (what is dropped — crossing/oncoming vehicles, signals,
  junctions, lane ends — is what the paper's observation cannot say);
* paper -> city-v1: the 66 entries, then what a city observation reads on an open road with no
  junction and no signal within 150 m: the two extra blocks empty (zeros: on S0-S5 every vehicle
  drives along the road), no signal (present 0, distance 1.5 = "beyond 150 m", no colour), next
  junction beyond 150 m, not in one, the end of the current lane at the road's end (min(150 m,
  remaining road) / 100), the lane continues, no lane to move to.

``hiril.evaluate`` wraps the test env with :class:`ObservationAdapter` when the run's training
scenario gave the other layout (its observation version: :func:`obs_version_of`), so a C3 policy
can be tested on S0-S5 and an S0 policy zero-shot on C1-C4 (issue 22, part 5). Kinematic only:
the paper's and the city's BEV rasters differ in their channels, not by a prefix.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hiril.env.city import CITY_FEATURES, CITY_OBS_SIZE, EXTRA_BLOCKS, LOOK_M
from hiril.env.observation import EGO_FEATURES, LANE_ROLES, VEHICLE_FEATURES

PAPER_SIZE = EGO_FEATURES + VEHICLE_FEATURES * len(LANE_ROLES)
"""The paper's kinematic observation with lane-role slots (66)."""
VERSIONS = ("paper", "city-v1")


def obs_version_of(scenario: str) -> str:
    """The kinematic observation version a scenario's env gives: "paper" (S0-S5 and other road specs)
    or its city spec's version ("city-v1")."""
    from hiril.env.scenario import load_scenario

    spec = load_scenario(scenario)
    return "paper" if spec.city is None else spec.city.observation


def open_road_city_features(remaining_road_m: float) -> np.ndarray:
    """The city-v1 features [84:94] on a road with no signal, no junction and a lane that runs to the
    road's end ``remaining_road_m`` ahead (hiril.env.city.city_obs with nothing to report)."""
    f = np.zeros(CITY_FEATURES, np.float32)
    f[1] = LOOK_M / 100.0  # no signal: its distance reads "beyond the look-ahead"
    f[5] = LOOK_M / 100.0  # next junction beyond the look-ahead; f[6] = 0: not in one
    f[7] = min(max(remaining_road_m, 0.0), LOOK_M) / 100.0  # the lane ends where the road does
    f[8] = 1.0  # the lane continues on the route; f[9] = 0: no lane to change to
    return f


def to_paper(obs: np.ndarray) -> np.ndarray:
    """A city-v1 observation read as the paper's (its first 66 entries)."""
    if obs.shape[-1] != CITY_OBS_SIZE:
        raise ValueError(f"a city-v1 observation has {CITY_OBS_SIZE} entries, got {obs.shape[-1]}")
    return np.ascontiguousarray(obs[..., :PAPER_SIZE])


def to_city(obs: np.ndarray, remaining_road_m: float) -> np.ndarray:
    """A paper observation (66, lane-role slots) read as city-v1 on an open road (module docstring)."""
    if obs.shape[-1] != PAPER_SIZE:
        raise ValueError(f"the paper's observation with lane-role slots has {PAPER_SIZE} entries, got "
                         f"{obs.shape[-1]} (a run trained with obs_slots='nearest' cannot be read as city-v1)")
    extra = np.zeros(VEHICLE_FEATURES * EXTRA_BLOCKS, np.float32)
    return np.concatenate([obs.astype(np.float32, copy=False), extra, open_road_city_features(remaining_road_m)])


class ObservationAdapter(gym.ObservationWrapper):
    """A kinematic env whose observations are given in another version (``to``): see the module docstring."""

    def __init__(self, env: gym.Env, to: str) -> None:
        super().__init__(env)
        base = env.unwrapped
        frm = getattr(base, "obs_version", "paper")
        if to not in VERSIONS or frm not in VERSIONS:
            raise ValueError(f"observation versions are {VERSIONS}; cannot adapt {frm!r} to {to!r}")
        if getattr(base, "_bev", None) is not None:
            raise ValueError("only the kinematic observation can be adapted across versions; the paper's and the "
                             "city's BEV rasters differ in their channels: evaluate a BEV run on its own kind of "
                             "scenario")
        self.source, self.target = frm, to
        size = CITY_OBS_SIZE if to == "city-v1" else PAPER_SIZE
        low, high = float(env.observation_space.low.min()), float(env.observation_space.high.max())
        self.observation_space = gym.spaces.Box(low, high, (size,), np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        if self.source == self.target:
            return observation
        if self.target == "paper":
            return to_paper(observation)
        base = self.env.unwrapped
        return to_city(observation, float(base.road.length) - float(base._s))
