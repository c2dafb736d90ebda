"""Shared BIQN-critic machinery of the HiRIL and HULA agents (paper §4.1, Eq. 13-15, 29-31).

Critic: Z_{theta,tau}(s, a) from hiril.nets.critic, target
r + gamma (1 - terminated) Z'_{theta_m, tau'_j}(s', pi'(s') + smoothing), quantile Huber
loss over k_theta x k_tau x k_tau samples (hiril.nets.losses), KL term weighted by
BIQNConfig.kl_weight. The critic trains on the executed action: a_RL for D1 rows, a_H for
D2 rows, which is Eq. (30)-(31). The Eq. (27) TD error is the one of the mean return
(Q-bar based): mean(target) - mean(Z(s, a)) over all theta and tau samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import torch
from torch import Tensor, nn

from hiril.agents.base import AgentConfig, BaseAgent, CriticStep
from hiril.agents.objectives import pool_batch
from hiril.nets.critic import BIQNConfig, BIQNCritic
from hiril.nets.losses import BIQNNoise, biqn_critic_terms, draw_biqn_noise

__all__ = ["DistributionalConfig", "DistributionalAgent"]


@dataclass(frozen=True)
class DistributionalConfig(AgentConfig):
    """AgentConfig plus the BIQN critic's own settings."""

    biqn: BIQNConfig = field(default_factory=BIQNConfig)
    """Critic widths, k_tau = k_theta = 8, kappa = 1 (Table A1), Bayesian layers, KL weight.
    The critic's widths are ``biqn.hidden``; ``hidden`` above sizes the actor."""

    target_drop: int = 2
    """Drop this many of the k_tau highest target samples per weight sample before the
    quantile loss (TQC, Kuznetsov et al. 2020). A single distributional critic has no twin
    to take a minimum over, and an actor climbing Q-bar exploits its overestimation; the
    paper says nothing on this. 0 = Eq. (13) as printed."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.biqn, BIQNConfig):
            raise TypeError(f"biqn must be a BIQNConfig, got {type(self.biqn).__name__}")
        if not isinstance(self.target_drop, int) or not 0 <= self.target_drop < self.biqn.k_tau:
            raise ValueError(f"target_drop must be an int in [0, biqn.k_tau={self.biqn.k_tau}), "
                             f"got {self.target_drop!r}")


class DistributionalAgent(BaseAgent):
    """BaseAgent with a BIQN critic; Q-bar (Eq. 14) drives the actor."""

    name: ClassVar[str] = "distributional"
    critic_in_policy: ClassVar[bool] = True

    def _build_critic(self, generator: torch.Generator) -> nn.Module:
        return BIQNCritic(self.obs_shape, self.act_dim, self.config.biqn, generator)

    def _pool_critic(self, per_sample: Tensor, delta: Tensor, weights: Tensor) -> Tensor:
        return pool_batch(per_sample, delta, weights)

    def _critic_noise(self, batch: int) -> BIQNNoise:
        cfg = self.config.biqn
        return draw_biqn_noise(self.critic, self.critic_target, batch, cfg.k_theta, cfg.k_tau, self.gen_learn)

    def _critic_step(self, b: dict[str, Tensor], next_act: Tensor, noise: BIQNNoise | None = None) -> CriticStep:
        cfg = self.config.biqn
        t = biqn_critic_terms(self.critic, self.critic_target, b["obs"], b["action"], b["reward"], b["next_obs"],
                              next_act, b["terminated"], self.config.gamma, cfg.k_theta, cfg.k_tau, cfg.kappa,
                              self.config.target_drop, self.gen_learn, noise)  # Eq. (13) target, Eq. (15) per row
        loss = self._pool_critic(t.per_sample, b["delta"], b["weights"])  # Eq. (29)
        if cfg.kl_weight > 0:
            loss = loss + cfg.kl_weight * t.kl
        return CriticStep(loss=loss, td_error=t.td_error, q_mean=t.q_bar.mean(), target_mean=t.target_mean.mean(),
                          kl=t.kl.detach())

    def _actor_noise(self, batch: int) -> tuple[Tensor, list[Tensor]]:
        cfg = self.config.biqn
        return self.critic.sample_taus(batch, cfg.k_tau, self.gen_learn), self.critic.draw(cfg.k_theta, self.gen_learn)

    def _q_for_actor(self, obs: Tensor, act: Tensor, noise: tuple[Tensor, list[Tensor]] | None = None) -> Tensor:
        cfg = self.config.biqn
        return self.critic.q_bar(obs, act, cfg.k_tau, cfg.k_theta, self.gen_learn, noise)  # Eq. (14), [B]
