"""What the console shows about the run and its operator, tallied from the gate's Transitions.

Pure bookkeeping (no zenoh): :class:`RunProgress` counts finished episodes and the
paper's rates as the console saw them since it started (hiril.metrics' definitions,
computed by hiril.metrics); :class:`OperatorStats`
counts one station's takeovers and seconds in control.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hiril.metrics import EpisodeMetrics, EpisodeRecorder, summarize


@dataclass
class RunProgress:
    """Episode tallies over every worker's Transitions (feed :meth:`add` in arrival order).

    Each (worker, episode) is an :class:`hiril.metrics.EpisodeRecorder`, and the rates are
    :func:`hiril.metrics.summarize` of the finished ones: one definition for every path."""

    latest_episode: dict[str, int] = field(default_factory=dict)
    """Per worker, the highest episode number seen."""
    _open: dict[tuple[str, int], EpisodeRecorder] = field(default_factory=dict)
    _done: list[EpisodeMetrics] = field(default_factory=list)

    def add(self, worker: str, episode: int, delta: int, terminated: bool, truncated: bool,
            info: dict[str, Any], reward: float = 0.0) -> None:
        """One transition of ``worker``'s ``episode`` (delta = 1 when a human drove it)."""
        key = (worker, episode)
        rec = self._open.setdefault(key, EpisodeRecorder(episode, worker))
        rec.step(float(reward), 0.0, bool(delta), info)
        self.latest_episode[worker] = max(episode, self.latest_episode.get(worker, -1))
        if terminated or truncated:
            self._done.append(self._open.pop(key).finish())

    def abort(self, worker: str, episode: int) -> None:
        """End ``worker``'s ``episode`` early (EpisodeAbort: the worker was lost); unknown episodes are ignored."""
        rec = self._open.pop((worker, episode), None)
        if rec is not None:
            self._done.append(rec.finish(end="worker_lost"))

    def to_dict(self) -> dict[str, float]:
        s = summarize(self._done)
        return {"episodes": s.episodes,
                "steps": sum(e.steps for e in self._done) + sum(r.steps for r in self._open.values()),
                "episode": max(self.latest_episode.values(), default=0),
                "success_rate": s.success_rate, "collision_rate": s.collision_rate,
                "episode_intervention_rate": s.episode_intervention_rate,
                "step_intervention_rate": s.step_intervention_rate}


@dataclass
class OperatorStats:
    """One station's takeovers and time in control (seconds on the caller's monotonic clock)."""

    takeovers: int = 0
    human_steps: int = 0
    seconds_in_control: float = 0.0
    _since: float | None = None

    def granted(self, now: float) -> None:
        if self._since is not None:  # a new grant while holding (preemption into us): close the old one
            self.seconds_in_control += now - self._since
        self.takeovers += 1
        self._since = now

    def ended(self, now: float) -> None:
        if self._since is not None:
            self.seconds_in_control += now - self._since
            self._since = None

    def to_dict(self, now: float) -> dict[str, float]:
        held = now - self._since if self._since is not None else 0.0
        return {"takeovers": self.takeovers, "human_steps": self.human_steps,
                "seconds_in_control": self.seconds_in_control + held}
