"""Who drives this step: the learner's risk-gated proposal or the operator (paper §5.1).

:class:`Gate` turns an agent, the intervention settings and an optional operator into
one decision per step, batched over workers. The embedded trainer calls it with B = 1;
the distributed gate service calls it with one row per simulator worker. Pure: no env,
no I/O; the scene is fetched lazily through a callable only when an operator must look.

Per algorithm (paper §6.1):

* hiril: Delta = DU(s, a_RL) > tau_risk (Eq. 22-23); DU(s, a_H) is scored as well for
  the TDRD priority (Eq. 28);
* hula:  Delta = Var_tau Z(s, a_RL) > tau_risk (help requested on return variance);
* iarl:  Delta = the operator's own danger judgement (hiril.operators.models.DangerMonitor);
* td3:   never (no human).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hiril.intervention import InterventionConfig, RiskThreshold, decide

__all__ = ["GateDecision", "Gate", "GATED_BY_RISK", "GATED_BY_OPERATOR"]

GATED_BY_RISK = ("hiril", "hula")
GATED_BY_OPERATOR = ("iarl",)


@dataclass(frozen=True)
class GateDecision:
    """One step's decision for B workers."""

    a_rl: np.ndarray  # [B, A] the learner's proposal (Eq. 21)
    risk_rl: np.ndarray  # [B] DU(s, a_RL) (hiril) / return variance (hula) / 0 (td3, iarl)
    delta: np.ndarray  # [B] bool: the operator drives (Eq. 23)


class Gate:
    """Risk gate around an agent (see the module docstring)."""

    def __init__(self, agent, intervention: InterventionConfig, has_operator: bool) -> None:
        self.agent = agent
        self.config = intervention
        self.has_operator = has_operator
        self.algo = agent.name
        self.threshold = RiskThreshold(intervention)

    @property
    def tau_risk(self) -> float:
        """The threshold Eq. (23) uses now (fixed, or the budget rule's current value)."""
        return self.threshold.tau

    def observe(self, delta: np.ndarray) -> None:
        """Feed the executed Delta of each row [B] (after holds) to the threshold rule."""
        if self.has_operator and self.algo in GATED_BY_RISK:
            self.threshold.observe(delta)

    def propose(
        self, obs: np.ndarray, explore: bool, wants_control: Callable[[int], bool] | None = None,
        holding: np.ndarray | None = None,
    ) -> GateDecision:
        """a_RL, its risk and Delta for a batch of observations [B, *obs_shape].

        wants_control(i): the operator's own judgement for row i (used for IARL only).
        holding: bool [B], rows whose takeover is younger than the minimum hold
            (EpisodeInterventions.holding): Delta stays I there.
        """
        a_rl = self.agent.act(obs, explore=explore)  # [B, A]
        b = a_rl.shape[0]
        risk = self.agent.risk(obs, a_rl)
        risk_rl = np.zeros(b) if risk is None else np.asarray(risk, dtype=np.float64)
        if not self.has_operator or self.algo not in GATED_BY_RISK + GATED_BY_OPERATOR:
            delta = np.zeros(b, dtype=bool)
        elif self.algo in GATED_BY_RISK:
            delta = decide(risk_rl, self.threshold.tau)  # Eq. (23)
        else:
            if wants_control is None:
                raise ValueError("IARL needs the operator's own judgement: pass wants_control")
            delta = decide(None, self.config.tau_risk, np.array([bool(wants_control(i)) for i in range(b)]))
        if holding is not None and self.has_operator:
            delta = delta | np.asarray(holding, dtype=bool)
        return GateDecision(a_rl=a_rl, risk_rl=risk_rl, delta=delta)

    def score_human(self, obs: np.ndarray, a_h: np.ndarray) -> np.ndarray:
        """DU(s, a_H) [B] for the Eq. (28) risk difference (HiRIL only; zeros otherwise)."""
        if self.algo != "hiril":
            return np.zeros(len(a_h))
        return np.asarray(self.agent.risk(obs, a_h), dtype=np.float64)
