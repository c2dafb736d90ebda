"""Episode metrics shared by the embedded trainer, the distributed learner and evaluation.

Definitions follow the paper (§6.1, §6.4):

* reward: cumulative environment reward of the episode, *excluding* the takeover onset
  shaping r_p of Eq. (25);
* surviving distance: distance travelled along the route before the goal or a failure (m);
* success: the goal line was reached without collision or departure;
* collision rate: fraction of episodes that ended in a collision;
* step-based intervention rate: human-driven steps / all steps;
* episode-based intervention rate: fraction of episodes with at least one takeover;
* a takeover *ends in a collision* when its episode's collision comes while the operator drives
  or within :data:`COLLISION_GRACE_STEPS` steps of the hand-back (not in the paper).

Per operator station (:class:`OperatorWorkload`, the gate's books; not in the paper): takeovers
answered, reaction time, seconds in control, the share of takeovers without a collision, and the
human effort per unit of policy improvement (seconds in control per percentage point of rolling
success gained), the idea of Fleet-DAgger's return on human effort (ROHE; Hoque et al., CoRL 2022,
and its IFL benchmark IFLB): what the fleet got for the humans' time.

One definition, one place: both training paths fill an :class:`EpisodeRecorder` step by
step, so "the run's metrics match the embedded trainer's definitions" holds by construction.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

COLLISION_GRACE_STEPS = 10
"""Steps after a hand-back (1 s at the env's 0.1 s) within which a collision still counts against the takeover."""

INFO_KEYS = ("distance_travelled", "success", "collision", "off_road", "timeout")
"""The env info fields :class:`EpisodeRecorder` reads (what a StepObs and a logged transition carry)."""


def step_info(info: Mapping[str, Any]) -> dict[str, Any]:
    """The metric fields of an env info dict, as plain floats / bools."""
    return {k: (bool(info[k]) if isinstance(info[k], (bool, np.bool_)) else float(info[k]))
            for k in INFO_KEYS if k in info}


@dataclass(frozen=True)
class EpisodeMetrics:
    """Metrics of one finished episode (units in field names where not obvious)."""

    episode: int
    steps: int
    reward: float
    """Sum of environment rewards, without the Eq. (25) onset shaping."""
    shaped_reward: float
    """Sum of the rewards the learner saw (environment reward + onset shaping)."""
    distance_m: float
    success: bool
    collision: bool
    off_road: bool
    timeout: bool
    human_steps: int
    takeovers: int
    """Number of takeover onsets (Delta_t = 1 and Delta_{t-1} = 0)."""
    fallback_steps: int = 0
    """Steps driven by the safe fallback because no operator was free (distributed mode)."""
    takeovers_collided: int = 0
    """Takeovers that ended in the episode's collision: while the operator drove, or within
    COLLISION_GRACE_STEPS steps after it handed back (0 or 1: a collision ends the episode)."""
    worker: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def intervened(self) -> bool:
        return self.takeovers > 0

    @property
    def step_intervention_rate(self) -> float:
        return self.human_steps / self.steps if self.steps else 0.0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["intervened"] = self.intervened
        d["step_intervention_rate"] = self.step_intervention_rate
        return d


def episode_scalars(row: Mapping[str, Any]) -> dict[str, float]:
    """The namespaced scalars of one finished episode, from its episodes.jsonl row
    (:meth:`EpisodeMetrics.to_dict`): ``rollout/`` (what the episode did) and ``human/`` (who
    drove it), with the names hiril.gate.intervention.EpisodeInterventions.summary uses.
    Booleans are 0/1; rewards in the env's reward units, distance in m."""
    return {
        "rollout/reward": float(row["reward"]),
        "rollout/reward_shaped": float(row["shaped_reward"]),
        "rollout/steps": float(row["steps"]),
        "rollout/distance_m": float(row["distance_m"]),
        "rollout/success": float(row["success"]),
        "rollout/collision": float(row["collision"]),
        "rollout/off_road": float(row["off_road"]),
        "rollout/timeout": float(row["timeout"]),
        "human/steps": float(row["human_steps"]),
        "human/step_rate": float(row["step_intervention_rate"]),
        "human/takeovers": float(row["takeovers"]),
        "human/intervened": float(row["intervened"]),
        "human/shaping": float(row["shaped_reward"]) - float(row["reward"]),
        "human/fallback_steps": float(row.get("fallback_steps", 0)),
        "human/takeovers_collided": float(row.get("takeovers_collided", 0)),
    }


class EpisodeRecorder:
    """Accumulates one episode step by step; :meth:`finish` returns :class:`EpisodeMetrics`."""

    def __init__(self, episode: int, worker: str = "") -> None:
        self.episode = episode
        self.worker = worker
        self.steps = 0
        self.reward = 0.0
        self.shaped_reward = 0.0
        self.human_steps = 0
        self.takeovers = 0
        self.fallback_steps = 0
        self._last_human = -1  # index of the last human-driven step
        self._prev_human = False
        self._last_info: Mapping[str, Any] = {}
        self.lookahead_steps: int | None = None  # None: no step came with a look-ahead flag (it is off)

    def step(
        self,
        reward: float,
        shaping: float,
        human: bool,
        info: Mapping[str, Any],
        fallback: bool = False,
        lookahead: bool | None = None,
    ) -> None:
        """Record one environment step.

        Args:
            reward: environment reward r_t (m-free units of the env's reward).
            shaping: the onset penalty added for the learner (0 when none), Eq. (25).
            human: Delta_t, whether a human (or simulated human) drove this step.
            info: the env's step info (distance_travelled, success, collision, off_road, timeout).
            fallback: whether the safe fallback controller drove this step.
            lookahead: whether the look-ahead takeover alone gave this step to the operator
                (hiril.gate.decision, ``GateDecision.ahead``); None when the look-ahead is off. Counted
                into ``extra["lookahead_steps"]`` once any step brings a flag.
        """
        if not math.isfinite(reward) or not math.isfinite(shaping):
            raise ValueError(f"non-finite reward {reward!r} / shaping {shaping!r} at step {self.steps}")
        self.steps += 1
        self.reward += float(reward)
        self.shaped_reward += float(reward) + float(shaping)
        if human:
            self.human_steps += 1
            self._last_human = self.steps - 1
            if not self._prev_human:
                self.takeovers += 1
        self.fallback_steps += int(fallback)
        if lookahead is not None:
            self.lookahead_steps = (self.lookahead_steps or 0) + int(lookahead)
        self._prev_human = bool(human)
        self._last_info = info

    def finish(self, **extra: Any) -> EpisodeMetrics:
        """The episode's metrics; ``extra`` goes to its ``extra`` field, with the red lights the ego ran
        (``red_lights_run``) on a city scenario, whose env counts them (success does not look at them),
        and the steps the look-ahead alone gave to the operator (``lookahead_steps``) where it is on."""
        info = self._last_info
        if "red_lights_run" in info:
            extra = {"red_lights_run": int(info["red_lights_run"]), **extra}
        if self.lookahead_steps is not None:
            extra = {**extra, "lookahead_steps": self.lookahead_steps}
        collided = (bool(info.get("collision", False)) and self.takeovers > 0
                    and self.steps - 1 - self._last_human <= COLLISION_GRACE_STEPS)
        return EpisodeMetrics(
            episode=self.episode,
            steps=self.steps,
            reward=self.reward,
            shaped_reward=self.shaped_reward,
            distance_m=float(info.get("distance_travelled", 0.0)),
            success=bool(info.get("success", False)),
            collision=bool(info.get("collision", False)),
            off_road=bool(info.get("off_road", False)),
            timeout=bool(info.get("timeout", False)),
            human_steps=self.human_steps,
            takeovers=self.takeovers,
            fallback_steps=self.fallback_steps,
            takeovers_collided=int(collided),
            worker=self.worker,
            extra=dict(extra),
        )


@dataclass(frozen=True)
class RateSummary:
    """Aggregates over a window of episodes (rates in [0, 1])."""

    episodes: int
    mean_reward: float
    mean_distance_m: float
    success_rate: float
    collision_rate: float
    episode_intervention_rate: float
    step_intervention_rate: float

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def summarize(episodes: Iterable[EpisodeMetrics]) -> RateSummary:
    """Summary over the given episodes; the step-based rate pools steps across episodes."""
    eps = list(episodes)
    n = len(eps)
    if n == 0:
        return RateSummary(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    steps = sum(e.steps for e in eps)
    return RateSummary(
        episodes=n,
        mean_reward=sum(e.reward for e in eps) / n,
        mean_distance_m=sum(e.distance_m for e in eps) / n,
        success_rate=sum(e.success for e in eps) / n,
        collision_rate=sum(e.collision for e in eps) / n,
        episode_intervention_rate=sum(e.intervened for e in eps) / n,
        step_intervention_rate=(sum(e.human_steps for e in eps) / steps) if steps else 0.0,
    )


class RollingSummary:
    """Summary over the last ``window`` episodes, for progress bars and live dashboards."""

    def __init__(self, window: int = 50) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self._eps: deque[EpisodeMetrics] = deque(maxlen=window)

    def add(self, ep: EpisodeMetrics) -> RateSummary:
        self._eps.append(ep)
        return summarize(self._eps)


@dataclass
class _Takeover:
    """One lease of a station, as the gate saw it (times in s on the gate's monotonic clock)."""

    station: str
    worker: str
    granted_at: float
    first_input_at: float | None = None
    ended_at: float | None = None
    collided: bool = False
    grace_left: int = COLLISION_GRACE_STEPS  # steps after the end still counted against it


@dataclass
class _Station:
    takeovers: int = 0
    reactions: list[float] = field(default_factory=list)
    held_s: float = 0.0
    steps: int = 0
    judged: int = 0
    collided: int = 0
    success_at_first: float | None = None  # the rolling success rate at its first takeover


@dataclass(frozen=True)
class StationWorkload:
    """One operator station's workload and quality (None: not defined yet)."""

    takeovers: int
    """Leases granted: the takeover alerts it got."""
    answered: int
    """Of those, the ones it answered with an active input (a driving key or button held)."""
    reaction_s_p50: float | None
    """Median time from the alert (the grant) to its first active input, s."""
    reaction_s_mean: float | None
    held_s: float
    """Seconds in control: lease time, grant to end, the open lease included (wall clock)."""
    steps: int
    """Steps it drove."""
    judged: int
    """Takeovers whose outcome is known (ended, and COLLISION_GRACE_STEPS steps or the episode passed)."""
    collision_free: float | None
    """Share of the judged takeovers that did not end in a collision."""
    effort_s_per_pp: float | None
    """Human effort per unit of policy improvement: held_s / (100 * (P_now - P_first)), seconds in
    control per percentage point the rolling success rate P (last ``window`` episodes of every
    worker) rose since this station's first takeover; None until P rose."""

    def as_metrics(self, prefix: str) -> dict[str, float]:
        """``{prefix + field: value}`` for the defined fields."""
        return {prefix + k: float(v) for k, v in asdict(self).items() if v is not None}


class OperatorWorkload:
    """Per-station takeover tallies from the gate's events (call in the order they happen).

    :meth:`granted` / :meth:`ended` for each lease (a LeaseGrant; a revoke, hand-back or
    preemption), :meth:`input` for each accepted OperatorInput, :meth:`step` for each finished
    step of a worker (who drove it, whether it collided, whether the episode ended, with success).
    Pure bookkeeping; times are seconds on the caller's clock."""

    def __init__(self, window: int = 50) -> None:
        self._stations: dict[str, _Station] = {}
        self._open: dict[tuple[str, str], _Takeover] = {}  # (station, worker) -> its lease now
        self._after: dict[str, list[_Takeover]] = {}  # worker -> ended takeovers in their grace steps
        self._over: set[str] = set()  # workers whose last step ended their episode
        self.rolling = RollingSummary(window)
        self.success_rate = 0.0
        """The rolling success rate P now (0 before any episode ended)."""

    def _st(self, station: str) -> _Station:
        return self._stations.setdefault(station, _Station())

    def granted(self, station: str, worker: str, t: float) -> None:
        st = self._st(station)
        if (station, worker) in self._open:  # a grant on top of a lease not seen ending: close it first
            self.ended(station, worker, t)
        st.takeovers += 1
        self._over.discard(worker)  # a grant is for a step to come: its episode goes on
        if st.success_at_first is None:
            st.success_at_first = self.success_rate
        self._open[(station, worker)] = _Takeover(station, worker, t)

    def input(self, station: str, worker: str, t: float, active: bool) -> None:
        tk = self._open.get((station, worker))
        if tk is not None and active and tk.first_input_at is None:
            tk.first_input_at = t
            self._st(station).reactions.append(t - tk.granted_at)

    def ended(self, station: str, worker: str, t: float) -> None:
        tk = self._open.pop((station, worker), None)
        if tk is None:
            return
        tk.ended_at = t
        self._st(station).held_s += t - tk.granted_at
        if tk.collided or worker in self._over:  # its episode is over: nothing more can count against it
            self._judge(tk)
        else:
            self._after.setdefault(worker, []).append(tk)

    def step(self, worker: str, driver: str, collision: bool, done: bool, success: bool = False) -> None:
        """A finished step of ``worker``; ``driver`` is the station that drove it ("" for the policy or
        the fallback)."""
        if driver:
            self._st(driver).steps += 1
        for (_, w), tk in self._open.items():
            if w == worker and collision:
                tk.collided = True
        after = []
        for tk in self._after.pop(worker, []):
            tk.grace_left -= 1
            tk.collided = tk.collided or collision
            if tk.collided or done or tk.grace_left <= 0:
                self._judge(tk)
            else:
                after.append(tk)
        if after:
            self._after[worker] = after
        if done:
            self._over.add(worker)
            self.success_rate = self.rolling.add(_outcome(success)).success_rate
        else:
            self._over.discard(worker)

    def worker_gone(self, worker: str) -> None:
        """``worker`` left mid-episode (its episode ends without a collision): judge what waited on it."""
        for tk in self._after.pop(worker, []):
            self._judge(tk)
        self._over.add(worker)

    def _judge(self, tk: _Takeover) -> None:
        st = self._st(tk.station)
        st.judged += 1
        st.collided += int(tk.collided)

    def summary(self, now: float) -> dict[str, StationWorkload]:
        """Every station's :class:`StationWorkload` at time ``now`` (open leases counted up to it)."""
        out = {}
        for sid, st in sorted(self._stations.items()):
            held = st.held_s + sum(now - tk.granted_at for (s, _), tk in self._open.items() if s == sid)
            gained = self.success_rate - st.success_at_first if st.success_at_first is not None else 0.0
            out[sid] = StationWorkload(
                takeovers=st.takeovers, answered=len(st.reactions),
                reaction_s_p50=float(np.median(st.reactions)) if st.reactions else None,
                reaction_s_mean=float(np.mean(st.reactions)) if st.reactions else None,
                held_s=held, steps=st.steps, judged=st.judged,
                collision_free=1.0 - st.collided / st.judged if st.judged else None,
                effort_s_per_pp=held / (100.0 * gained) if gained > 0 else None)
        return out

    def as_metrics(self, now: float, prefix: str = "human/") -> dict[str, float]:
        """``human/station/<station>/<field>`` for every station, and ``human/success_rolling`` (P)."""
        out = {f"{prefix}success_rolling": self.success_rate}
        for sid, w in self.summary(now).items():
            out.update(w.as_metrics(f"{prefix}station/{sid}/"))
        return out


def _outcome(success: bool) -> EpisodeMetrics:
    """A stand-in finished episode carrying only its success, for RollingSummary's success rate."""
    return EpisodeMetrics(episode=0, steps=1, reward=0.0, shaped_reward=0.0, distance_m=0.0, success=bool(success),
                          collision=False, off_road=False, timeout=False, human_steps=0, takeovers=0)
