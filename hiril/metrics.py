"""Episode metrics shared by the embedded trainer, the distributed learner and evaluation.

Definitions follow the paper (§6.1, §6.4):

* reward: cumulative environment reward of the episode, *excluding* the takeover onset
  shaping r_p of Eq. (25);
* surviving distance: distance travelled along the route before the goal or a failure (m);
* success: the goal line was reached without collision or departure;
* collision rate: fraction of episodes that ended in a collision;
* step-based intervention rate: human-driven steps / all steps;
* episode-based intervention rate: fraction of episodes with at least one takeover.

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
        self._prev_human = False
        self._last_info: Mapping[str, Any] = {}

    def step(
        self,
        reward: float,
        shaping: float,
        human: bool,
        info: Mapping[str, Any],
        fallback: bool = False,
    ) -> None:
        """Record one environment step.

        Args:
            reward: environment reward r_t (m-free units of the env's reward).
            shaping: the onset penalty added for the learner (0 when none), Eq. (25).
            human: Delta_t, whether a human (or simulated human) drove this step.
            info: the env's step info (distance_travelled, success, collision, off_road, timeout).
            fallback: whether the safe fallback controller drove this step.
        """
        if not math.isfinite(reward) or not math.isfinite(shaping):
            raise ValueError(f"non-finite reward {reward!r} / shaping {shaping!r} at step {self.steps}")
        self.steps += 1
        self.reward += float(reward)
        self.shaped_reward += float(reward) + float(shaping)
        if human:
            self.human_steps += 1
            if not self._prev_human:
                self.takeovers += 1
        self.fallback_steps += int(fallback)
        self._prev_human = bool(human)
        self._last_info = info

    def finish(self, **extra: Any) -> EpisodeMetrics:
        info = self._last_info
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
