"""TD3 (Fujimoto et al., 2018) with prioritized replay: the paper's DRL baseline (§6.1).

Twin-Q critic with clipped double-Q targets, target policy smoothing, delayed actor
(-Q1 on the batch). Priorities: Eq. (27) with the TD error of Q1. No human terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor, nn

from hiril.agents.base import AgentConfig, BaseAgent, CriticStep
from hiril.agents.objectives import twin_q_target
from hiril.nets.twin_q import TwinQ

__all__ = ["TD3Config", "TD3Agent"]


@dataclass(frozen=True)
class TD3Config(AgentConfig):
    """TD3 + PER: the shared AgentConfig (Table A1 defaults), nothing else."""


class TD3Agent(BaseAgent):
    """TD3 + PER. ``risk`` is None: this agent never asks for help."""

    name: ClassVar[str] = "td3"
    critic_in_policy: ClassVar[bool] = False

    def __init__(self, obs_shape: tuple[int, ...], act_dim: int, config: TD3Config = TD3Config()) -> None:
        if not isinstance(config, AgentConfig):
            raise TypeError(f"config must be a TD3Config, got {type(config).__name__}")
        super().__init__(obs_shape, act_dim, config)

    def _build_critic(self, generator: torch.Generator) -> nn.Module:
        return TwinQ(self.obs_shape, self.act_dim, self.config.hidden, self.config.conv_channels, generator)

    def _critic_step(self, b: dict[str, Tensor], next_act: Tensor, noise: None = None) -> CriticStep:
        with torch.no_grad():
            q1_next, q2_next = self.critic_target(b["next_obs"], next_act)  # [B], [B]
            y = twin_q_target(q1_next, q2_next, b["reward"], b["terminated"], self.config.gamma)  # [B]
        q1, q2 = self.critic(b["obs"], b["action"])  # [B], [B]; the executed action (a_RL or a_H)
        per_sample = (q1 - y) ** 2 + (q2 - y) ** 2  # [B]
        loss = self._pool_critic(per_sample, b["delta"], b["weights"])
        return CriticStep(loss=loss, td_error=(y - q1).detach(), q_mean=q1.detach().mean(), target_mean=y.mean())

    def _pool_critic(self, per_sample: Tensor, delta: Tensor, weights: Tensor) -> Tensor:
        """IS-weighted mean over the batch."""
        return (weights * per_sample).mean()

    def _q_for_actor(self, obs: Tensor, act: Tensor, noise: None = None) -> Tensor:
        return self.critic.q1(obs, act)  # [B]; a deterministic critic: no draws
