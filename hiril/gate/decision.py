"""Who drives this step: the learner's risk-gated proposal or the operator (paper §5.1).

The one per-step decision of both runtimes. :class:`Gate` turns an agent, the
intervention settings and an optional operator into the step's decision:

1. :meth:`Gate.propose` (batched over workers): a_RL (Eq. 21), its risk, and Delta of
   Eq. (23) against the threshold in force, held on for rows whose takeover is younger
   than the minimum hold (``EpisodeInterventions.holding``);
2. :meth:`Gate.settle` (per worker, once it is known who drives: the policy, the operator,
   or, in the distributed runtime, the fallback when no station answers): the executed
   action (Eq. 22), DU(s, a_H) for Eq. (28), the transition's labels, and the step counted
   by the threshold rule (the budget counts every worker's steps);
3. ``EpisodeInterventions.record`` (per worker, when the env has stepped): Eq. (25).

The embedded trainer calls them with B = 1; the gate service calls ``propose`` with one
row per waiting worker and adds only I/O and station arbitration. Pure: no env, no I/O;
the scene is fetched lazily through a callable only when an operator must look.

Per algorithm (paper §6.1):

* hiril: Delta = DU(s, a_RL) > tau_risk (Eq. 22-23); DU(s, a_H) is scored as well for
  the TDRD priority (Eq. 28);
* hula:  Delta = Var_tau Z(s, a_RL) > tau_risk (help requested on return variance);
* iarl:  Delta = the operator's own danger judgement (hiril.operators.models.DangerMonitor);
* td3:   never (no human).

With ``InterventionConfig.takeover_score = "random"`` (hiril, hula) Eq. (23) compares a fresh
u ~ U(0, 1) per row with tau instead of the risk: the random-takeover control, the same budget
spent at moments chosen without the critic. du_rl is still the agent's risk.

With ``InterventionConfig.lookahead_steps`` > 0 (hiril, hula; not in the paper) a row the policy
would drive is rolled ahead with the greedy policy (hiril.gate.intention.Lookahead, on the row's
episode model the caller passes); where that predicts a collision, its score counts
``lookahead_gain`` times against tau (inf: it goes to the operator whatever the score).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hiril.gate.intention import IntentionModel, Lookahead
from hiril.gate.intervention import (
    GATED_BY_RISK,
    InterventionConfig,
    RiskThreshold,
    blend,
    check_for_algo,
    decide,
    resolve_lookahead,
)

__all__ = ["GateDecision", "Settled", "Gate", "GATED_BY_RISK", "GATED_BY_OPERATOR", "SOURCES", "TAKEOVER_REASONS",
           "takeover_reason"]

GATED_BY_OPERATOR = ("iarl",)
SOURCES = ("rl", "human", "fallback")
"""Who drove a step: the policy, the operator, or the safe fallback (no station answered in time)."""
TAKEOVER_REASONS = ("risk", "lookahead", "monitor")
"""Why a takeover is asked for (TakeoverRequest.reason; what the console tells the person)."""


def takeover_reason(algo: str, ahead: bool) -> str:
    """The reason of a takeover Delta of Eq. (23) started: ``lookahead`` when the look-ahead alone
    gave the step to the operator (:attr:`GateDecision.ahead`), ``monitor`` for IARL (the operator's
    own danger judgement), else ``risk`` (the score, DU or HULA's return variance, over tau)."""
    if ahead:
        return "lookahead"
    return "monitor" if algo in GATED_BY_OPERATOR else "risk"


@dataclass(frozen=True)
class GateDecision:
    """One step's decision for B workers."""

    a_rl: np.ndarray  # [B, A] the learner's proposal (Eq. 21)
    du_rl: np.ndarray  # [B] DU(s, a_RL) (hiril) / return variance (hula) / 0 (td3, iarl)
    delta: np.ndarray  # [B] bool: the operator drives (Eq. 23)
    ahead: np.ndarray | None = None  # [B] bool: given to the operator by the look-ahead alone (None: off)


@dataclass(frozen=True)
class Settled:
    """One worker's settled step: what is executed and the labels its transition carries."""

    action: np.ndarray  # [A] float32, executed: a_H for human and fallback steps, else a_RL (Eq. 22)
    a_rl: np.ndarray  # [A] float32
    a_h: np.ndarray  # [A] float32, the operator's (or fallback's) action; zeros on RL steps
    du_rl: float  # DU(s, a_RL) (>= 0)
    du_h: float  # DU(s, a_H) for Eq. (28) (hiril, human and fallback steps; else 0)
    delta: bool  # the label Delta of Eq. (24): the operator drove (the fallback is no demonstration)
    source: str  # one of SOURCES


class Gate:
    """Risk gate around an agent (see the module docstring)."""

    def __init__(self, agent, intervention: InterventionConfig, has_operator: bool, seed: int = 0) -> None:
        self.agent = agent
        self.has_operator = has_operator
        self.algo = agent.name
        if intervention.lookahead_steps == "auto":  # the entry points resolve it first; a Gate built alone here
            intervention = resolve_lookahead(intervention, self.algo, has_operator=has_operator)[0]
        self.config = intervention
        self.threshold = RiskThreshold(intervention)
        if has_operator:
            check_for_algo(intervention, self.algo, obs="kinematic")  # the look-ahead checks each episode's obs
        # The control's draws: a generator of their own, so that the policy's and the operator's stay as they are.
        self.rng = np.random.default_rng([seed, 0x7A4E])
        self.lookahead: Lookahead | None = None
        if intervention.lookahead_steps > 0 and has_operator:
            self.lookahead = Lookahead(agent, intervention.lookahead_steps, intervention.lookahead_every,
                                       intervention.lookahead_traffic)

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
        holding: np.ndarray | None = None, models: list[IntentionModel | None] | None = None,
    ) -> GateDecision:
        """a_RL, its risk and Delta for a batch of observations [B, *obs_shape].

        wants_control(i): the operator's own judgement for row i (used for IARL only).
        holding: bool [B], rows whose takeover is younger than the minimum hold
            (EpisodeInterventions.holding): Delta stays I there.
        models: row i's episode rollout model (:meth:`Lookahead.model`; None: that row is not
            looked ahead), used when the look-ahead is on (``self.lookahead``).
        """
        a_rl = self.agent.act(obs, explore=explore)  # [B, A]
        b = a_rl.shape[0]
        risk = self.agent.risk(obs, a_rl)
        du_rl = np.zeros(b) if risk is None else np.asarray(risk, dtype=np.float64)
        score = du_rl
        if not self.has_operator or self.algo not in GATED_BY_RISK + GATED_BY_OPERATOR:
            delta = np.zeros(b, dtype=bool)
        elif self.algo in GATED_BY_RISK:
            score = du_rl if self.config.takeover_score == "du" else self.rng.random(b)
            delta = decide(score, self.threshold.tau)  # Eq. (23), or the random control
        else:
            if wants_control is None:
                raise ValueError("IARL needs the operator's own judgement: pass wants_control")
            delta = decide(None, self.config.tau_risk, np.array([bool(wants_control(i)) for i in range(b)]))
        if holding is not None and self.has_operator:
            delta = delta | np.asarray(holding, dtype=bool)
        ahead = None
        if self.lookahead is not None:  # rows the policy would drive: a predicted collision raises their score
            ahead = np.zeros(b, dtype=bool)
            gain, tau = self.config.lookahead_gain, self.threshold.tau
            for i in range(b):
                m = models[i] if models is not None else None
                if not delta[i] and m is not None and (gain == np.inf or gain * score[i] > tau) \
                        and self.lookahead.collides(m, np.asarray(obs[i]), a_rl[i]):
                    ahead[i] = True  # Eq. (23) on gain x score: given to the operator by the look-ahead
            delta = delta | ahead
        return GateDecision(a_rl=a_rl, du_rl=du_rl, delta=delta, ahead=ahead)

    def settle(self, obs: np.ndarray, a_rl: np.ndarray, du_rl: float, source: str,
               a_h: np.ndarray | None = None) -> Settled:
        """One worker's step once it is known who drives (``source``, one of SOURCES).

        obs: [*obs_shape] s_t; a_rl: [A] this step's proposal and du_rl its risk (from
        :meth:`propose`); a_h: [A] the operator's action (source "human") or the fallback's
        ("fallback"). Counts the step for the threshold rule: the budget spends every step taken
        away from the policy, the fallback's too."""
        if source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
        a_rl = np.asarray(a_rl, dtype=np.float32)
        if source == "rl":
            h, du_h = np.zeros_like(a_rl), 0.0
        else:
            if a_h is None:
                raise ValueError(f"a {source} step needs the action it executes (a_h)")
            h = np.asarray(a_h, dtype=np.float32)
            du_h = float(self.score_human(np.asarray(obs)[None], h[None])[0])
        # Stored DU values are >= 0: the unbiased epistemic estimate (--du-mode epistemic) can fall
        # below 0 by sampling noise, and the wire carries DU as a non-negative score.
        delta = source == "human"
        action = blend(a_rl[None], h[None], np.array([source != "rl"]))[0]  # Eq. (22)
        self.observe(np.array([source != "rl"]))
        return Settled(action=action, a_rl=a_rl, a_h=h, du_rl=max(float(du_rl), 0.0), du_h=max(du_h, 0.0), delta=delta,
                       source=source)

    def score_human(self, obs: np.ndarray, a_h: np.ndarray) -> np.ndarray:
        """DU(s, a_H) [B] for the Eq. (28) risk difference (HiRIL only; zeros otherwise)."""
        if self.algo != "hiril":
            return np.zeros(len(a_h))
        return np.asarray(self.agent.risk(obs, a_h), dtype=np.float64)
