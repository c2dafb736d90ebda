"""HiRIL agent (paper §5, Algorithm 1): BIQN critic, TDRD replay priorities, BC on human rows.

- risk = DU(s, a_RL) (Eq. 16-20; dual, epistemic or aleatoric mode), compared with
  tau_risk in hiril.gate.intervention (Eq. 22-23);
- critic loss Eq. (29)-(31): D1 and D2 rows use the executed action; by default the two
  expectations are pooled separately (E_D1 + E_D2), ``critic_pooling="batch"`` uses one mean;
- priorities Eq. (28): |mean TD| + eps + [human] exp(DU(s, a_RL) - DU(s, a_H)) with the DU
  values the gate stored with the transition (``rd_du="current"``: re-scored by the current critic);
- actor loss Eq. (32): E_D1[-Q-bar(s, pi(s))] + lambda E_D2[||pi(s) - a_H||^2], delayed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from torch import Tensor, nn

from hiril.agents.base import BCConfig
from hiril.agents.distributional import DistributionalAgent, DistributionalConfig
from hiril.agents.objectives import pool_batch, pool_d1_d2
from hiril.replay.buffer import ReplayBatch
from hiril.replay.priorities import tdrd_priority
from hiril.risk import DUMode, du_numpy, dual_uncertainty

__all__ = ["HiRILConfig", "HiRILAgent"]

_POOLING = ("per_set", "batch")


@dataclass(frozen=True)
class HiRILConfig(BCConfig, DistributionalConfig):
    """HiRIL settings and the paper's ablation switches (Fig. 6, Fig. 8); BC's are BCConfig's (shared
    with IARL)."""

    du_mode: Literal["dual", "epistemic", "aleatoric"] = "dual"
    """Risk score: "dual" (Eq. 16-20), "epistemic" or "aleatoric" only (Fig. 6 ablation)."""
    risk_difference: bool = True
    """The exp(DU_RL - DU_H) term of Eq. (28); False is the "no RD" ablation (Eq. 27 for all)."""
    rd_du: Literal["stored", "current"] = "stored"
    """DU values in the Eq. (28) RD term: the ones the gate stored at takeover time ("stored"),
    or DU(s, a_RL) and DU(s, a_H) re-scored by the current critic at update time ("current";
    costs two DU passes over the human rows of each batch)."""
    rd_scale: float | None = 1.0
    """kappa of the scale-free risk difference in the Eq. (28) priority (hiril.replay.priorities.
    tdrd_priority): RD = kappa (DU_RL - DU_H) / (|DU_RL| + |DU_H|); None = exp(DU_RL - DU_H) as
    printed, which made single rows dominate the replay on S0."""
    critic_pooling: Literal["per_set", "batch"] = "per_set"
    """Eq. (29) as written, E_D1[.] + E_D2[.] each a mean over its own rows ("per_set"),
    or one IS-weighted mean over the batch ("batch")."""

    def __post_init__(self) -> None:
        super().__post_init__()
        modes = [m.value for m in DUMode]
        if self.du_mode not in modes:
            raise ValueError(f"du_mode must be one of {modes}, got {self.du_mode!r}")
        self._check_bc()
        if self.rd_du not in ("stored", "current"):
            raise ValueError(f"rd_du must be 'stored' or 'current', got {self.rd_du!r}")
        if self.rd_scale is not None and not self.rd_scale > 0:
            raise ValueError(f"rd_scale must be > 0 or None (Eq. (28) as printed), got {self.rd_scale}")
        if self.critic_pooling not in _POOLING:
            raise ValueError(f"critic_pooling must be one of {_POOLING}, got {self.critic_pooling!r}")
        if self.biqn.k_tau < 2:
            raise ValueError("biqn.k_tau must be >= 2 so DU has a tau variance")
        if self.du_mode != DUMode.ALEATORIC.value and (self.biqn.k_theta < 2 or self.biqn.bayesian_layers == 0):
            raise ValueError(f"du_mode={self.du_mode} needs a Bayesian critic (biqn.bayesian_layers >= 1) "
                             "and biqn.k_theta >= 2; use du_mode='aleatoric' otherwise")


class HiRILAgent(DistributionalAgent):
    """The paper's method. Setting ``tau_risk``/``r_p``/shaping lives in hiril.gate.intervention."""

    name: ClassVar[str] = "hiril"

    def __init__(self, obs_shape: tuple[int, ...], act_dim: int, config: HiRILConfig = HiRILConfig()) -> None:
        if not isinstance(config, HiRILConfig):
            raise TypeError(f"config must be a HiRILConfig, got {type(config).__name__}")
        super().__init__(obs_shape, act_dim, config)

    def _fast_critic(self) -> nn.Module | None:
        return self.critic if self.config.biqn.shared_taus else None

    def risk(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """DU(s, a) [B] in the configured mode (Eq. 16-20), K_theta x K_tau = biqn.k_theta x k_tau."""
        cfg = self.config.biqn
        fast = self.fast_policy(len(obs))
        if fast is not None and fast.has_critic:  # the gate's per-step case: the NumPy mirror
            o = self._check_obs(obs)
            a = self._check_act(act, o.shape[0])
            taus = self.rng_fast.random(cfg.k_tau, dtype=np.float32)  # one set shared by the batch (shared_taus)
            z = fast.critic_z(o, a, taus, fast.bayes_samples(cfg.k_theta, self.rng_fast))  # [B, K_theta, K_tau]
            return du_numpy(z.astype(np.float64), DUMode(self.config.du_mode), float(cfg.sigma_z))  # Eq. (16)-(20)
        o = self._obs_tensor(obs)
        a = self._act_tensor(act, o.shape[0])
        du = dual_uncertainty(self.critic, o, a, cfg.k_theta, cfg.k_tau, self.config.du_mode, self.gen_act)
        return du.cpu().numpy().astype(np.float64)

    def _pool_critic(self, per_sample: Tensor, delta: Tensor, weights: Tensor) -> Tensor:
        pool = pool_d1_d2 if self.config.critic_pooling == "per_set" else pool_batch
        return pool(per_sample, delta, weights)  # Eq. (29)

    def _bc_mask(self, delta: Tensor) -> Tensor:
        # Eq. (32): -Q-bar over D1 only, BC over D2 (also with bc off: D2 rows stay out of -Q-bar).
        return delta

    def _priorities(self, td_error: np.ndarray, batch: ReplayBatch, eps: float) -> np.ndarray:
        du_rl, du_h = batch.du_rl, batch.du_h
        human = np.asarray(batch.delta, dtype=bool)
        if self.config.risk_difference and self.config.rd_du == "current" and human.any():
            du_rl, du_h = du_rl.astype(np.float64), du_h.astype(np.float64)
            du_rl[human], du_h[human] = self._du(batch.obs[human], batch.a_rl[human], batch.a_h[human])
        return tdrd_priority(td_error, human, du_rl, du_h, eps, risk_difference=self.config.risk_difference,
                             rd_scale=self.config.rd_scale)  # Eq. (28)

    def _du(self, obs: np.ndarray, a_rl: np.ndarray, a_h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """DU(s, a_RL) and DU(s, a_H) [H] by the current critic, one pass (learner's generator)."""
        o = self._obs_tensor(obs)
        both = self._act_tensor(np.concatenate([a_rl, a_h]), 2 * o.shape[0])
        cfg = self.config.biqn
        du = dual_uncertainty(self.critic, o.repeat(2, *([1] * (o.dim() - 1))), both, cfg.k_theta, cfg.k_tau,
                              self.config.du_mode, self.gen_learn).cpu().numpy().astype(np.float64)
        return du[: o.shape[0]], du[o.shape[0]:]
