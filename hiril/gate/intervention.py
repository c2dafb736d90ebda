"""Risk-gated takeover logic (paper §5.1), pure and free of I/O.

Used identically by the embedded trainer and the distributed gate service:

1. ``decide(agent.risk(s, a_RL), tau_risk, operator_flag)``  Eq. (23): who acts this step
   (``takeover`` for risk-gated agents; IARL's risk is None and the operator's flag decides).
2. ``blend(a_rl, a_h, delta)``            Eq. (22): the executed action.
3. ``EpisodeInterventions.record(...)``   Eq. (25): onset shaping, once per takeover,
   plus the per-episode counters; the reported reward never includes shaping.

One step, as the trainer and the gate do it::

    a_rl  = agent.act(obs, explore=True)                       # Eq. (21)
    delta = decide(agent.risk(obs, a_rl), cfg.tau_risk, flag)  # Eq. (23)
    a_h   = operator action for rows with delta (zeros elsewhere)
    du_h  = agent.risk(obs, a_h) on those rows (0 elsewhere)   # for Eq. (28)
    a     = blend(a_rl, a_h, delta)                            # Eq. (22)
    ... env.step(a) -> r ...
    rec   = book.record(delta_i, r_i)                          # Eq. (25), per worker
    store Transition(obs, a, rec.reward_shaped, ..., delta, a_rl, a_h, du_rl, du_h)
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

__all__ = ["InterventionConfig", "RiskThreshold", "GATED_BY_RISK", "AUTO_LOOKAHEAD_STEPS", "check_for_algo",
           "resolve_lookahead", "settle_lookahead", "decide", "takeover", "blend",
           "onset", "shaped_reward", "StepRecord", "EpisodeInterventions"]


@dataclass(frozen=True)
class InterventionConfig:
    """Who drives each step (Eq. 22-23), when the threshold moves, and the onset shaping
    (Eq. 25). The one source of these defaults: hiril.train, hiril.gate, hiril.up and
    compose all nest this class (``--tau-risk``, ``--threshold`` ... on every CLI)."""

    tau_risk: float = 0.1
    """Takeover threshold of Eq. (23) on the agent's risk score (hiril: DU; hula: return variance):
    constant with --threshold fixed, the starting value with --threshold budget. The paper gives
    no value; 0.1 from a first sweep on S0 (docs/results/tau-sweep.md)."""
    threshold: Literal["fixed", "budget"] = "budget"
    """How tau_risk moves. "budget" (default): tau adapts so that the human-driven fraction of
    steps tracks budget_start -> budget_end (:class:`RiskThreshold`); DU still decides *which*
    steps go to the human, the budget how many. "fixed": Eq. (23) as printed; with a fixed tau the
    takeover rate drifted to 0 or 1 on S0 (docs/results/s0-fixed-tau/)."""
    budget_start: float = 0.8
    """"budget" threshold: target human-step fraction at the start."""
    budget_end: float = 0.1
    """"budget" threshold: target human-step fraction after budget_decay_steps env steps, kept afterwards."""
    budget_decay_steps: int = 30_000
    """"budget" threshold: env steps of the linear decay (the exploration schedule's length)."""
    threshold_lr: float = 0.02
    """"budget" threshold: step of log(tau_risk) per env step and unit of (human - budget): with the
    human driving every step against a budget of 0.5, tau doubles in about 70 steps."""
    r_p: float = -1.0
    """Onset shaping of Eq. (25) (<= 0), added to r_t once per takeover; excluded from the reported reward."""
    shaping: bool = True
    """Apply Eq. (25); --no-shaping is the paper's ablation."""
    takeover_score: Literal["du", "random"] = "du"
    """What Eq. (23) compares with tau: "du" (the method: hiril's DU(s, a_RL), hula's return
    variance) or "random", a control the paper lacks: a fresh u ~ U(0, 1) per step, so that the
    same budget buys takeovers at moments chosen without the critic (DU is still computed, stored
    and used for the Eq. (28) priority). With --threshold budget the human share is the same as
    with "du"; with --threshold fixed it is 1 - tau_risk. hiril and hula only."""
    min_hold_steps: int = 10
    """Once a takeover starts, the operator keeps control for at least this many steps (10 = 1 s
    at 0.1 s/step) before Eq. (23) can hand back. Not in the paper: with a per-step rule, DU
    hovering at tau flips control every 100 ms, which no person can follow and which multiplies
    the Eq. (25) onsets. 1 = the paper's per-step Eq. (23)."""

    lookahead_steps: int | Literal["auto"] = 0
    """Look-ahead takeovers (issue 21; not in the paper): > 0 rolls the greedy policy this many env
    steps ahead from each step the policy would drive (a_RL first, the operator's intention model:
    hiril.gate.intention.Lookahead); where the rollout predicts a collision, the risk score counts
    ``lookahead_gain`` times in Eq. (23), so the operator gets such steps first. A takeover is then
    kept while the score so raised stays above tau. hiril and hula, kinematic observations. 0 (the
    default) = off: Eq. (23) on the risk score alone, as in the paper. "auto": AUTO_LOOKAHEAD_STEPS
    (20, 2 s) for hiril with the DU score on the kinematic observation of S0-S5 or another road spec,
    with an operator; 0 elsewhere (td3, iarl, hula, --takeover-score random, --obs bev, the city
    routes), where each entry point says so in one log line (:func:`resolve_lookahead`). Not the
    default: it trains with 3x fewer collisions in both runtimes, but its distributed runs' greedy
    policies were weaker on S3 / S5 (docs/results/s0-lookahead)."""
    lookahead_every: int = 5
    """The look-ahead's greedy policy re-chooses its action every this many rolled steps (held in
    between), as the console's intention does (5: 0.5 s)."""
    lookahead_traffic: Literal["constant", "idm"] = "constant"
    """How the look-ahead moves the other vehicles it sees: "constant" (the default) keeps each one's
    speed along its lane; "idm" rolls them by IDM with their vType's parameters, as SUMO drives them,
    so that a follower brakes for the rolled ego and a vehicle behind a slower one closes up
    (hiril.gate.intention.IdmTraffic; docs/results/s0-lookahead compares the two as a detector).
    The console's intention keeps constant velocity."""
    lookahead_gain: float = 10.0
    """A predicted collision multiplies the step's risk score by this before Eq. (23) compares it with
    tau, so that the budget still sets how many steps the operator drives and a predicted collision
    only goes first: early in training (a large budget) every one is taken, later only those whose
    score is high as well. inf = every predicted collision is taken whatever the budget (which the
    human share can then exceed: docs/results/s0-lookahead)."""

    def __post_init__(self) -> None:
        if not np.isfinite(self.tau_risk):
            raise ValueError(f"tau_risk must be finite, got {self.tau_risk}")
        if self.threshold not in ("fixed", "budget"):
            raise ValueError(f"threshold must be 'fixed' (Eq. 23) or 'budget', got {self.threshold!r}")
        if self.threshold == "budget":
            if not self.tau_risk > 0:
                raise ValueError("the budget threshold adapts log(tau_risk): tau_risk must be > 0, "
                                 f"got {self.tau_risk}")
            for name in ("budget_start", "budget_end"):
                v = getattr(self, name)
                if not 0.0 <= v <= 1.0:
                    raise ValueError(f"{name} is a fraction of env steps and must be in [0, 1], got {v}")
            if not isinstance(self.budget_decay_steps, int) or self.budget_decay_steps < 0:
                raise ValueError(f"budget_decay_steps must be an int >= 0, got {self.budget_decay_steps!r}")
            if not self.threshold_lr > 0:
                raise ValueError(f"threshold_lr must be > 0, got {self.threshold_lr}")
        if not np.isfinite(self.r_p):
            raise ValueError(f"r_p must be finite, got {self.r_p}")
        if self.r_p > 0:
            raise ValueError(f"r_p is added at takeover onset and must be <= 0 (a penalty), got {self.r_p}")
        if self.takeover_score not in ("du", "random"):
            raise ValueError("takeover_score must be 'du' (Eq. 23) or 'random' (the control), "
                             f"got {self.takeover_score!r}")
        if self.lookahead_steps != "auto" and (not isinstance(self.lookahead_steps, int)
                                               or isinstance(self.lookahead_steps, bool) or self.lookahead_steps < 0):
            raise ValueError(f"lookahead_steps must be 'auto' or an int >= 0 (0 = off), got {self.lookahead_steps!r}")
        steps = AUTO_LOOKAHEAD_STEPS if self.lookahead_steps == "auto" else self.lookahead_steps
        if not isinstance(self.lookahead_every, int) or self.lookahead_every < 1 \
                or (steps and self.lookahead_every > steps):
            raise ValueError(f"lookahead_every must be an int in [1, lookahead_steps={steps}], "
                             f"got {self.lookahead_every!r}")
        if self.lookahead_traffic not in ("constant", "idm"):
            raise ValueError(f"lookahead_traffic must be 'constant' or 'idm', got {self.lookahead_traffic!r}")
        if not self.lookahead_gain >= 1:  # also refuses NaN
            raise ValueError(f"lookahead_gain multiplies the risk score of a predicted collision and must be >= 1 "
                             f"(inf: always take over), got {self.lookahead_gain}")
        if not isinstance(self.min_hold_steps, int) or self.min_hold_steps < 1:
            raise ValueError("min_hold_steps must be an int >= 1 (1 = the paper's per-step rule), "
                             f"got {self.min_hold_steps!r}")


AUTO_LOOKAHEAD_STEPS = 20
"""What ``lookahead_steps="auto"`` rolls where it applies: 20 env steps (2 s), the setting every
look-ahead run of docs/results/s0-lookahead trained with."""

GATED_BY_RISK = ("hiril", "hula")
"""The algorithms whose Eq. (23) compares a risk score with tau (DU; HULA's return variance)."""


def check_for_algo(config: InterventionConfig, algo: str, obs: str = "kinematic", scenario: str | None = None) -> None:
    """Refuse, at start-up and naming the option, what ``config`` asks of an algorithm that has no risk
    score for Eq. (23) to compare (td3, iarl) or of an observation the look-ahead cannot roll: the
    random takeover score and the look-ahead are for hiril and hula, the look-ahead for the kinematic
    observation of S0-S5 and other road specs only (not BEV, not a city ``scenario``'s layout, whose
    signal and junction features the rollout cannot rebuild)."""
    gated = GATED_BY_RISK
    asked = config.lookahead_steps != "auto" and config.lookahead_steps > 0  # "auto" turns itself off there
    if config.takeover_score != "du" and algo not in gated:
        raise ValueError(f"--algo {algo} has no option --takeover-score (applies to {', '.join(gated)}): it replaces "
                         "the risk score of Eq. (23), which only those have")
    if asked and algo not in gated:
        raise ValueError(f"--algo {algo} has no option --lookahead-steps (applies to {', '.join(gated)}): it raises "
                         "the risk score of Eq. (23), which only those have")
    if asked and obs != "kinematic":
        raise ValueError(f"--lookahead-steps rolls kinematic observations only (the env's bicycle model and "
                         f"observation function), not --obs {obs}: drop one of them")
    version = _city_layout(scenario) if asked else None
    if version is not None:
        raise ValueError(f"--lookahead-steps rolls the kinematic observation of S0-S5 and other road specs; "
                         f"scenario {scenario!r} is a city route (observation {version!r}: signals and "
                         "junctions the rollout cannot rebuild): drop --lookahead-steps")


def _city_layout(scenario: str | None) -> str | None:
    """The observation version of ``scenario`` where it is not the paper's layout the look-ahead rolls
    (a city route's), else None (None too where the scenario is not known: a gate)."""
    if scenario is None:
        return None
    from hiril.env.obs_adapt import obs_version_of

    version = obs_version_of(scenario)
    return None if version == "paper" else version


def settle_lookahead(owner: Any, algo: str, obs: str = "kinematic", scenario: str | None = None,
                     has_operator: bool = True) -> None:
    """For an entry point's frozen config ``owner`` (hiril.train, hiril.up, hiril.gate): refuse what
    ``owner.intervention`` asks that cannot apply (:func:`check_for_algo`), make its "auto" a number in
    place (config.json records it, hiril.up hands it on) and keep the line to log at start in
    ``owner.lookahead_note`` (not a field)."""
    check_for_algo(owner.intervention, algo, obs, scenario)
    resolved, why = resolve_lookahead(owner.intervention, algo, obs, scenario, has_operator)
    object.__setattr__(owner, "intervention", resolved)
    object.__setattr__(owner, "lookahead_note", why)


def resolve_lookahead(config: InterventionConfig, algo: str, obs: str = "kinematic", scenario: str | None = None,
                      has_operator: bool = True) -> tuple[InterventionConfig, str]:
    """``config`` with ``lookahead_steps="auto"`` made a number, and one line saying what is in force
    and why (each entry point logs it). "auto" is on (AUTO_LOOKAHEAD_STEPS) for hiril with the DU
    score on a kinematic observation of S0-S5 or another road spec, with an operator, and off (0)
    elsewhere: HULA, the random-takeover control and the paper's experiments keep Eq. (23) alone unless
    asked, and where it cannot roll (bev, a city ``scenario``) it stays off without the refusal an
    explicit ``--lookahead-steps N`` gets there (:func:`check_for_algo`). ``scenario`` None: not known
    here (a gate; the look-ahead then checks each worker's episode). A number is kept as given."""
    if config.lookahead_steps != "auto":
        n = config.lookahead_steps
        return config, (f"look-ahead takeovers: {n} steps, gain {config.lookahead_gain:g} (--lookahead-steps {n})"
                        if n else "look-ahead takeovers: off (--lookahead-steps 0: Eq. (23) on the risk score alone; "
                                  "--lookahead-steps auto turns them on where they apply)")
    why = None
    if algo != "hiril":
        why = f"--algo {algo}" + (" (the look-ahead is on for hiril only unless asked)" if algo in GATED_BY_RISK
                                  else " (no risk score for Eq. (23))")
    elif not has_operator:
        why = "no operator (nothing to hand a takeover to)"
    elif config.takeover_score != "du":
        why = f"--takeover-score {config.takeover_score} (a control: takeovers at moments chosen without the critic)"
    elif obs != "kinematic":
        why = f"--obs {obs} (the rollout rebuilds kinematic observations only)"
    elif (version := _city_layout(scenario)) is not None:
        why = f"scenario {scenario!r} is a city route (observation {version!r}, which the rollout cannot rebuild)"
    if why is not None:
        return (dataclasses.replace(config, lookahead_steps=0),
                f"look-ahead takeovers: off (--lookahead-steps auto): {why}; --lookahead-steps N asks for them")
    return (dataclasses.replace(config, lookahead_steps=AUTO_LOOKAHEAD_STEPS),
            f"look-ahead takeovers: {AUTO_LOOKAHEAD_STEPS} steps, gain {config.lookahead_gain:g} "
            "(--lookahead-steps auto; --lookahead-steps 0: Eq. (23) on the risk score alone, as in the paper)")


class RiskThreshold:
    """tau_risk of Eq. (23), fixed (the paper) or adapted to a human-time budget.

    Why a budget: DU is in squared return units and has an aleatoric floor (traffic makes
    returns spread even for the best action), and both the floor and the scale move as the
    critic learns. With a constant tau the takeover rate drifted to 0 in one S0 seed and to
    1 in the other (docs/results/s0-fixed-tau); a person's time is the scarce resource a
    deployment actually budgets. The "budget" rule keeps Eq. (23)'s form, Delta = DU > tau_t,
    and moves tau_t by a stochastic-approximation step on log tau (Robbins-Monro) so that
    the human-driven fraction of steps h_t tracks the schedule rho_t:

        log tau_{t+1} = log tau_t + eta * (h_t - rho_t)

    (h_t counts minimum-hold steps too, so the budget is what the operator really spends).
    The fixed point is the (1 - rho) quantile of DU(s, a_RL) under the current policy.
    """

    LOG_TAU_BOUND = 50.0  # |log tau| stays below this: e^50 is beyond any DU in float32 use

    def __init__(self, config: InterventionConfig) -> None:
        self.config = config
        self.log_tau = math.log(config.tau_risk) if config.threshold == "budget" else 0.0
        self.steps = 0

    @property
    def tau(self) -> float:
        c = self.config
        return c.tau_risk if c.threshold == "fixed" else math.exp(self.log_tau)

    def budget(self) -> float:
        """rho_t: the target human-step fraction now (linear from budget_start to budget_end)."""
        c = self.config
        if c.budget_decay_steps <= 0:
            return c.budget_end
        frac = min(self.steps / c.budget_decay_steps, 1.0)
        return c.budget_start + frac * (c.budget_end - c.budget_start)

    def observe(self, human: np.ndarray) -> None:
        """Account executed steps: ``human`` bool [B], True where the operator drove."""
        c = self.config
        for h in np.asarray(human, dtype=bool).reshape(-1):
            if c.threshold == "budget":
                self.log_tau += c.threshold_lr * (float(h) - self.budget())
                self.log_tau = min(max(self.log_tau, -self.LOG_TAU_BOUND), self.LOG_TAU_BOUND)
            self.steps += 1

    def state_dict(self) -> dict[str, Any]:
        return {"log_tau": self.log_tau, "steps": self.steps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.log_tau, self.steps = float(state["log_tau"]), int(state["steps"])


def load_threshold(path: Path | None) -> dict[str, float] | None:
    """The takeover threshold's state (RiskThreshold.state_dict: ``log_tau``, ``steps``) a gate of the
    run kept in --hold-dir (hiril.gate.service writes it), and ``tau`` in force then (None when absent)."""
    if path is None or not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        if not (isinstance(data, dict) and isinstance(data.get("log_tau"), float | int)
                and math.isfinite(data["log_tau"]) and isinstance(data.get("steps"), int) and data["steps"] >= 0):
            raise ValueError("not an object with a finite log_tau and an int steps >= 0")
    except ValueError as exc:
        raise ValueError(f"{path}: cannot read the takeover threshold's state ({exc}); it is written by the gate "
                         "(atomically), so fix or delete it (deleting it starts the threshold again from "
                         "--tau-risk and the budget's schedule from its start)") from None
    return data


def run_tau(run: Path, run_cfg: Mapping[str, Any], checkpoint_tau: Callable[[], float | None]) -> float | None:
    """tau_risk a run had reached: the fixed value of its config.json; else its checkpoint's
    (``checkpoint_tau()``, called only then: an embedded run's budget rule); else the last one its
    distributed gate kept in ``gate/threshold-<run>.json`` (--hold-dir, one run name only); None when
    none is known (hiril.evaluate --operator, the console's review page)."""
    iv = run_cfg.get("intervention") or {}
    if iv.get("threshold") == "fixed" and "tau_risk" in iv:
        return float(iv["tau_risk"])
    tau = checkpoint_tau()
    if tau is not None:
        return float(tau)
    kept = sorted((Path(run) / "gate").glob("threshold-*.json"))
    state = load_threshold(kept[0]) if len(kept) == 1 else None
    return math.exp(float(state["log_tau"])) if state is not None else None


def takeover(risk: np.ndarray, tau_risk: float) -> np.ndarray:
    """Eq. (23): Delta_t = I where risk(s_t, a_t^RL) > tau_risk (strict), else 0.

    risk: float [B] (DU for HiRIL, return variance for HULA). Returns bool [B].
    NaN risk is an error, not a silent "no takeover".
    """
    r = np.asarray(risk, dtype=np.float64)
    if np.any(np.isnan(r)):
        raise ValueError("risk contains NaN; the critic produced an invalid score")
    return r > tau_risk


def decide(risk: np.ndarray | None, tau_risk: float, operator_flag: np.ndarray | None = None) -> np.ndarray:
    """Delta_t for a batch [B] (bool): Eq. (23) from the agent's risk score, or, for agents
    without one (risk None: IARL), the operator's own takeover flag."""
    if risk is not None:
        return takeover(risk, tau_risk)
    if operator_flag is None:
        raise ValueError("this agent has no risk score (risk is None): pass the operator's takeover flag")
    return np.asarray(operator_flag, dtype=bool)


def blend(a_rl: np.ndarray, a_h: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Eq. (22): a_t = (I - Delta_t) a_t^RL + Delta_t a_t^H.

    a_rl, a_h: [B, A]; delta: bool [B] (Delta is I or 0 for all action dims).
    Returns [B, A] float32.
    """
    rl, h = np.asarray(a_rl, dtype=np.float32), np.asarray(a_h, dtype=np.float32)
    d = np.asarray(delta, dtype=bool)
    if rl.shape != h.shape or rl.ndim != 2 or d.shape != rl.shape[:1]:
        raise ValueError(f"blend needs a_rl and a_h [B, A] and delta [B], got {rl.shape}, {h.shape}, {d.shape}")
    return np.where(d[:, None], h, rl)  # [B, A]


def onset(delta: np.ndarray, delta_prev: np.ndarray) -> np.ndarray:
    """The indicator of Eq. (25): (Delta_t = I) and (Delta_{t-1} = 0), bool [B]."""
    return np.asarray(delta, dtype=bool) & ~np.asarray(delta_prev, dtype=bool)


def shaped_reward(reward: np.ndarray, delta: np.ndarray, delta_prev: np.ndarray, r_p: float) -> np.ndarray:
    """Eq. (25): r_t^shape = r_t + r_p * [(Delta_t = I) and (Delta_{t-1} = 0)], float64 [B]."""
    return np.asarray(reward, dtype=np.float64) + r_p * onset(delta, delta_prev)


class StepRecord(NamedTuple):
    """What ``EpisodeInterventions.record`` returns for one step."""

    reward_shaped: float  # r_t^shape, goes to the replay buffer
    onset: bool  # True on the first step of a takeover
    shaping: float  # r_t^shape - r_t: r_p at an onset (with shaping on), else 0.0;
    #                 pass it to hiril.metrics.EpisodeRecorder.step(shaping=...)


class EpisodeInterventions:
    """Per-episode takeover bookkeeping for one worker (Delta_{t-1}, counts, rewards).

    Owns the Eq. (25) decision (which needs Delta_{t-1}); episode metrics for reports
    come from hiril.metrics.EpisodeRecorder, fed with ``StepRecord.shaping``.

    Call ``record(delta, reward)`` once per env step, ``reset()`` at episode start.
    Delta_{-1} = 0, so a takeover on the first step is an onset.
    """

    def __init__(self, config: InterventionConfig = InterventionConfig()) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.prev_delta = False  # Delta_{t-1}
        self.run_length = 0  # consecutive human steps ending at t-1
        self.steps = 0
        self.human_steps = 0
        self.takeovers = 0  # number of onsets
        self.reward = 0.0  # reported return: env reward only, no shaping
        self.reward_shaped = 0.0  # what the learner saw
        self.shaping = 0.0  # sum of r_p terms

    def record(self, delta: bool, reward: float) -> StepRecord:
        """Account one step: ``delta`` = the human acted, ``reward`` = the env reward r_t."""
        if not np.isfinite(reward):
            raise ValueError(f"env reward must be finite, got {reward}")
        d = bool(delta)
        r_p = self.config.r_p if self.config.shaping else 0.0
        is_onset = bool(onset(d, self.prev_delta))  # Eq. (25) indicator
        shaped = float(shaped_reward(reward, d, self.prev_delta, r_p))  # Eq. (25)
        bonus = r_p * is_onset  # = shaped - reward
        self.steps += 1
        self.human_steps += int(d)
        self.takeovers += int(is_onset)
        self.reward += float(reward)
        self.reward_shaped += shaped
        self.shaping += bonus
        self.prev_delta = d
        self.run_length = self.run_length + 1 if d else 0
        return StepRecord(reward_shaped=shaped, onset=is_onset, shaping=bonus)

    @property
    def holding(self) -> bool:
        """Whether the current takeover is younger than ``min_hold_steps``: Delta_t stays I."""
        return 0 < self.run_length < self.config.min_hold_steps

    @property
    def intervened(self) -> bool:
        """Whether any step of this episode was human-driven (episode-based rate)."""
        return self.human_steps > 0

    @property
    def step_rate(self) -> float:
        """Fraction of this episode's steps driven by the human (step-based rate)."""
        return self.human_steps / self.steps if self.steps else 0.0

    def summary(self) -> dict[str, float]:
        """Namespaced per-episode metrics (``human/``, ``rollout/``)."""
        return {
            "rollout/reward": self.reward,
            "rollout/reward_shaped": self.reward_shaped,
            "rollout/steps": float(self.steps),
            "human/steps": float(self.human_steps),
            "human/takeovers": float(self.takeovers),
            "human/step_rate": self.step_rate,
            "human/intervened": float(self.intervened),
            "human/shaping": self.shaping,
        }
