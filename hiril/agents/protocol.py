"""The agent contract used by the trainer, the learner and the gate service, and the
typed stats an update returns (the caller logs them; agents never do I/O)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hiril.replay.buffer import ReplayBuffer

__all__ = ["Agent", "UpdateStats"]


@dataclass(frozen=True)
class UpdateStats:
    """What one ``update`` did. Actor fields are None on steps without an actor update."""

    n_updates: int
    critic_loss: float
    td_abs_mean: float
    q_mean: float
    target_mean: float
    critic_grad_norm: float
    is_weight_mean: float
    priority_mean: float
    human_fraction: float
    """Fraction of the batch from D2 (human-driven)."""
    du_rl_mean: float
    """Mean stored DU(s, a_RL) of the batch."""
    kl: float | None = None
    actor_loss: float | None = None
    q_pi_mean: float | None = None
    bc_loss: float | None = None
    """E_{D2} ||pi(s) - a_H||^2 (before lambda) over the rows cloned; None without any or without BC."""
    bc_kept: float | None = None
    """Share of the batch's human rows the Q-filter let BC clone (``bc_filter="q"``; None otherwise)."""
    actor_grad_norm: float | None = None

    def to_dict(self, prefix: str = "train/") -> dict[str, float]:
        """Namespaced scalars for logging; None fields are left out."""
        return {prefix + f.name: float(getattr(self, f.name))
                for f in fields(self) if getattr(self, f.name) is not None}


@runtime_checkable
class Agent(Protocol):
    """The contract the trainer, the learner and the gate service use.

    The takeover decision itself is not here: hiril.gate.intervention.decide compares
    ``risk`` with tau_risk (Eq. 23) or, when ``risk`` is None (IARL), uses the
    operator's own flag.
    """

    name: str
    """"hiril" | "td3" | "iarl" | "hula"."""
    obs_shape: tuple[int, ...]
    act_dim: int
    env_steps: int
    """Exploratory actions taken so far; drives the Eq. (21) noise schedule."""
    n_updates: int
    """Critic updates done so far."""

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """obs [B, *obs_shape] -> float32 actions [B, A] in [-1, 1] (Eq. (21) noise when explore)."""
        ...

    def risk(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray | None:
        """Risk score float64 [B] of (s, a) compared with tau_risk (Eq. 23): DU for hiril
        (configured mode), return variance for hula; None for td3 and iarl."""
        ...

    def update(self, replay: ReplayBuffer, batch_size: int | None = None) -> UpdateStats:
        """Sample a batch (PER), one critic step, the delayed actor/target step, write new priorities."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Nets, targets, optimizers, counters, RNG states (torch.load(weights_only=True)-safe)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; training then continues bit-identically."""
        ...

    def policy_state(self) -> dict[str, Any]:
        """Just what an actor-side process needs: actor (+ critic if it scores risk) and env_steps."""
        ...

    def load_policy_state(self, state: dict[str, Any]) -> None:
        """Apply a learner's :meth:`policy_state` on the acting side."""
        ...
