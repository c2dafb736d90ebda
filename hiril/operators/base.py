"""The operator interface: anything that drives the ego from the privileged scene.

Simulated humans (expert, erroneous, novice) and the bridge to a person's console all
implement it, so the gate can hand control to any of them through the env's own
action space.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from hiril.env.scene import Scene


@runtime_checkable
class Operator(Protocol):
    """A driver: ``act`` maps a Scene to an action float32 (2,) = (steer, accel) in [-1, 1]."""

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (clears internal state; ``seed`` seeds any randomness)."""
        ...

    def act(self, scene: Scene) -> np.ndarray:
        """The action for the current scene: float32 array of shape (2,), values in [-1, 1]."""
        ...
