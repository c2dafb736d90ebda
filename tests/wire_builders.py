"""Wire messages for tests that need many of them (tests/conftest.py puts this folder on sys.path)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hiril.transport.messages import Transition, obs_to_bytes


def rl_transition(episode: int, step: int, worker: str = "w0", sender: str = "gate-0", fill: float = 0.0,
                  **fields: Any) -> Transition:
    """A policy-driven (``source="rl"``) Transition of a 66-value observation filled with ``fill``;
    ``fields`` override any other field."""
    o, shape = obs_to_bytes(np.full(66, fill, np.float32))
    base: dict[str, Any] = dict(
        sender=sender, worker=worker, episode=episode, step=step, obs=o, next_obs=o, obs_shape=shape,
        action=[0.0, 0.0], action_rl=[0.0, 0.0], action_h=None, reward=0.0, reward_shaped=0.0, terminated=False,
        truncated=False, du_rl=0.1, du_h=None, delta=0, source="rl", station="", weight_version=0)
    return Transition(**{**base, **fields})
