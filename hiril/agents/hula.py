"""HULA (Singi et al., 2024), the paper's uncertainty-triggered help baseline (§6.1).

Asks for help when the return variance of its distributional critic is high
(hiril.risk.return_variance, compared with tau_risk in hiril.gate.intervention). It does not
change the learning: no behaviour cloning, no imitation, no risk-difference priority;
human rows are ordinary off-policy data for the critic (Eq. 27 PER) and the actor
(-Q-bar on every row). The critic is plain IQN by default (``biqn.bayesian_layers=0``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from hiril.agents.distributional import DistributionalAgent, DistributionalConfig
from hiril.nets.critic import BIQNConfig
from hiril.risk import return_variance

__all__ = ["HULAConfig", "HULAAgent"]


@dataclass(frozen=True)
class HULAConfig(DistributionalConfig):
    """Distributional TD3 + PER; the help request uses the return variance."""

    biqn: BIQNConfig = field(default_factory=lambda: BIQNConfig(bayesian_layers=0))
    """IQN critic (no Bayesian layers) with Table A1 widths and k_tau = 8."""
    risk_k_tau: int = 32
    """Tau samples of the return-variance estimate."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.risk_k_tau, int) or self.risk_k_tau < 2:
            raise ValueError(f"risk_k_tau must be an int >= 2 (a variance needs 2 samples), got {self.risk_k_tau!r}")


class HULAAgent(DistributionalAgent):
    name: ClassVar[str] = "hula"

    def __init__(self, obs_shape: tuple[int, ...], act_dim: int, config: HULAConfig = HULAConfig()) -> None:
        if not isinstance(config, HULAConfig):
            raise TypeError(f"config must be a HULAConfig, got {type(config).__name__}")
        super().__init__(obs_shape, act_dim, config)

    def risk(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """Var_tau Z(s, a) [B] (k_theta = 1 for the IQN critic, else averaged over weight samples)."""
        o = self._obs_tensor(obs)
        a = self._act_tensor(act, o.shape[0])
        k_theta = 1 if self.config.biqn.bayesian_layers == 0 else self.config.biqn.k_theta
        v = return_variance(self.critic, o, a, self.config.risk_k_tau, k_theta, self.gen_act)
        return v.cpu().numpy().astype(np.float64)
