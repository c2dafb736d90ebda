"""IARL (Wang et al., 2018), the paper's imitation + intervention baseline (§6.1).

The operator decides when to intervene by its own danger judgement (the agent's
``risk`` is None; the trainer passes the operator's flag as Delta). Human actions
replace the exploratory ones, the reward gets the intervention penalty (onset shaping,
hiril.gate.intervention), and the actor adds behaviour cloning on the human rows:
Eq. (32)'s form, -Q1 on D1 + lambda * ||pi(s) - a_H||^2 on D2. TD3 critic, Eq. (27) PER.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from torch import Tensor

from hiril.agents.base import BCConfig
from hiril.agents.td3 import TD3Agent, TD3Config

__all__ = ["IARLConfig", "IARLAgent"]


@dataclass(frozen=True)
class IARLConfig(BCConfig, TD3Config):
    """TD3 + PER settings plus behaviour cloning on the human rows (BCConfig, shared with HiRIL:
    the same lambda, so that the two differ in what triggers a takeover, not in how they imitate)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check_bc()


class IARLAgent(TD3Agent):
    """TD3 + PER + BC on operator-chosen takeovers."""

    name: ClassVar[str] = "iarl"

    def __init__(self, obs_shape: tuple[int, ...], act_dim: int, config: IARLConfig = IARLConfig()) -> None:
        if not isinstance(config, IARLConfig):
            raise TypeError(f"config must be an IARLConfig, got {type(config).__name__}")
        super().__init__(obs_shape, act_dim, config)

    def _bc_mask(self, delta: Tensor) -> Tensor:
        return delta if self.config.bc else delta & False
