"""IARL (Wang et al., 2018), the paper's imitation + intervention baseline (§6.1).

The operator decides when to intervene by its own danger judgement (the agent's
``risk`` is None; the trainer passes the operator's flag as Delta). Human actions
replace the exploratory ones, the reward gets the intervention penalty (onset shaping,
hiril.gate.intervention), and the actor adds behaviour cloning on the human rows:
Eq. (32)'s form, -Q1 on D1 + lambda * ||pi(s) - a_H||^2 on D2. TD3 critic, Eq. (27) PER.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

from torch import Tensor

from hiril.agents.td3 import TD3Agent, TD3Config

__all__ = ["IARLConfig", "IARLAgent"]


@dataclass(frozen=True)
class IARLConfig(TD3Config):
    """TD3 + PER settings plus the behaviour-cloning weight."""

    bc_weight: float = 100.0
    """lambda of the BC term on human rows (the paper gives none; HiRIL's value, so that the two
    differ in what triggers a takeover, not in how strongly they imitate)."""
    bc: bool = True
    """Behaviour cloning on human rows; False drops it (then IARL's actor is TD3's)."""
    q_normalize: bool = True
    """Divide the actor's Q term by mean |Q| (TD3+BC), as for HiRIL (see hiril_actor_loss)."""
    bc_filter: Literal["none", "q"] = "none"
    """Which human rows BC clones: "none" every one (Eq. (32) as printed); "q" only those whose action
    the critic rates above the policy's own, Q-bar(s, a_H) > Q-bar(s, pi(s)) (the Q-filter of Nair et
    al. 2018, AWAC's idea): a row it rates below trains the actor by -Q-bar like a policy row, so a
    bad operator's mistakes are not copied (issue 21; as HiRILConfig.bc_filter)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.bc_weight >= 0:
            raise ValueError(f"bc_weight (lambda) must be >= 0, got {self.bc_weight}")
        if self.bc_filter not in ("none", "q"):
            raise ValueError(f"bc_filter must be 'none' or 'q', got {self.bc_filter!r}")


class IARLAgent(TD3Agent):
    """TD3 + PER + BC on operator-chosen takeovers."""

    name: ClassVar[str] = "iarl"

    def __init__(self, obs_shape: tuple[int, ...], act_dim: int, config: IARLConfig = IARLConfig()) -> None:
        if not isinstance(config, IARLConfig):
            raise TypeError(f"config must be an IARLConfig, got {type(config).__name__}")
        super().__init__(obs_shape, act_dim, config)

    @property
    def bc_weight(self) -> float:
        return self.config.bc_weight if self.config.bc else 0.0

    def _bc_mask(self, delta: Tensor) -> Tensor:
        return delta if self.config.bc else delta & False
