"""What the console shows about the run and its operator, tallied from the gate's Transitions.

Pure bookkeeping (no zenoh): :class:`RunProgress` counts finished episodes and the
paper's rates as the console saw them since it started (same definitions as
hiril.metrics: success / collision rate per episode, episode-based intervention =
episodes with any human step, step-based = human steps / steps); :class:`OperatorStats`
counts one station's takeovers and seconds in control.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class _Episode:
    steps: int = 0
    human_steps: int = 0


@dataclass
class RunProgress:
    """Episode tallies over every worker's Transitions (feed :meth:`add` in arrival order)."""

    episodes: int = 0
    successes: int = 0
    collisions: int = 0
    intervened: int = 0
    steps: int = 0
    human_steps: int = 0
    latest_episode: dict[str, int] = field(default_factory=dict)
    """Per worker, the highest episode number seen."""
    _open: dict[tuple[str, int], _Episode] = field(default_factory=dict)

    def add(self, worker: str, episode: int, delta: int, terminated: bool, truncated: bool,
            info: dict[str, Any]) -> None:
        """One transition of ``worker``'s ``episode`` (delta = 1 when a human drove it)."""
        ep = self._open.setdefault((worker, episode), _Episode())
        ep.steps += 1
        ep.human_steps += int(delta)
        self.steps += 1
        self.human_steps += int(delta)
        self.latest_episode[worker] = max(episode, self.latest_episode.get(worker, -1))
        if terminated or truncated:
            self.abort(worker, episode, finished=True, info=info)

    def abort(self, worker: str, episode: int, *, finished: bool = False, info: dict[str, Any] | None = None) -> None:
        """End ``worker``'s ``episode`` (an EpisodeAbort counts as an episode that neither succeeded nor crashed)."""
        ep = self._open.pop((worker, episode), None)
        if ep is None and not finished:
            return
        ep = ep or _Episode()
        info = info or {}
        self.episodes += 1
        self.successes += int(bool(info.get("success", False)))
        self.collisions += int(bool(info.get("collision", False)))
        self.intervened += int(ep.human_steps > 0)

    def to_dict(self) -> dict[str, float]:
        n = self.episodes
        return {"episodes": n, "steps": self.steps,
                "episode": max(self.latest_episode.values(), default=0),
                "success_rate": self.successes / n if n else 0.0,
                "collision_rate": self.collisions / n if n else 0.0,
                "episode_intervention_rate": self.intervened / n if n else 0.0,
                "step_intervention_rate": self.human_steps / self.steps if self.steps else 0.0}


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
