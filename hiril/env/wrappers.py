"""Control-noise wrapper of the paper's robustness test (§6.3): zero-mean Gaussian noise with a
standard deviation of 5% of the control range added to every action before the env sees it."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class ControlNoise(gym.ActionWrapper):
    """a_env = clip(a + n, low, high), n ~ N(0, (std_fraction * (high - low))^2) per dimension.

    The noise generator is seeded from ``seed`` and re-seeded from reset(seed=...), so a
    seeded episode sees the same noise sequence every time.
    """

    def __init__(self, env: gym.Env, std_fraction: float = 0.05, seed: int | None = None) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise TypeError(f"ControlNoise needs a Box action space, got {type(env.action_space).__name__}")
        if not 0.0 <= std_fraction <= 1.0:
            raise ValueError(f"std_fraction must be in [0, 1] (0.05 = 5% of the control range), got {std_fraction}")
        self.std = std_fraction * (env.action_space.high - env.action_space.low)  # per dimension
        self._rng = np.random.default_rng(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0x5E])
        return super().reset(seed=seed, options=options)

    def action(self, action: np.ndarray) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if not np.isfinite(a).all():
            return a  # let the env raise its ValueError on NaN/inf
        noisy = a + self._rng.normal(0.0, 1.0, a.shape) * self.std
        space = self.action_space
        return np.clip(noisy, space.low, space.high).astype(space.dtype)
