"""A run's transitions, takeover by takeover, and the exact replay of an episode (docs/console.md, "Review").

:class:`RunLog` reads a run directory (``config.json`` + ``transitions.log``, hiril.transport.translog:
the learner's, or hiril.train's) into its episodes, and :meth:`RunLog.takeovers` lists the
takeovers: each maximal run of consecutive steps with Delta_t = 1 in one worker-episode, with who
drove (``source`` human or fallback, the station), where it started, DU(s, a_RL) at the trigger
(the step that handed over) and how it ended.

:func:`replay_episode` drives a fresh :class:`hiril.env.DriveEnv` with the episode's reset seed
through the logged actions and reads back the world (one Scene per step, for the canvas), checking
every step against the log: the observation the agent saw (the training view of the env's, rebuilt
with the run's view options and seed), s_{t+1}, r_t, terminated, truncated and the metric info.
With the same code, scenario and seed they agree exactly (float32 bytes, tests/console/test_review.py);
a step that does not is reported, not hidden. Known cause: a step a person drove in the
distributed runtime whose inputs changed within the step (late binding) is logged with its
time-weighted mean action, which drives the bicycle model differently from the pieces.

Which seed: the embedded trainer's worker ``""`` uses the run's ``seed``; hiril.up's ``sim-<i>``
uses ``seed + i`` (hiril.up.stack); episode e resets with ``seed * 100_003 + e``
(:func:`hiril.env.training_view.episode_seed`). Other workers need ``seeds={worker: seed}``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hiril.env.training_view import TrainingView, episode_seed
from hiril.metrics import COLLISION_GRACE_STEPS, step_info
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.messages import Transition, TransitionMessage, obs_from_bytes
from hiril.transport.translog import LOG_NAME, read_records

_UP_WORKER = re.compile(r"^sim-(\d+)$")
OUTCOMES = ("collision", "off_road", "success", "timeout", "handed_back", "log_ends")
"""How a takeover ended: the worker collided while it was held or within COLLISION_GRACE_STEPS after (as
hiril.metrics judges it); else the episode ended while it was held (off the road, goal, time limit);
else control went back to the policy; else the log stops inside it."""


@dataclass(frozen=True)
class Takeover:
    """One takeover: steps ``start`` .. ``start + steps - 1`` of a worker-episode had Delta_t = 1."""

    id: int
    worker: str
    episode: int
    start: int
    steps: int
    source: str
    """"human" (a station drove) or "fallback" (the safe fallback braked: no station was free)."""
    station: str
    du_trigger: float
    """DU(s, a_RL) of the first step (Eq. (16)): what made the gate hand over."""
    outcome: str
    """One of :data:`OUTCOMES`."""
    episode_steps: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class RunLog:
    """A run directory's config and transitions, grouped by (worker, episode), steps in order."""

    path: Path
    config: dict[str, Any]
    episodes: dict[tuple[str, int], list[Transition]] = field(default_factory=dict)
    rejected: int = 0

    @classmethod
    def read(cls, run_dir: Path | str) -> RunLog:
        p = Path(run_dir)
        cfg_path, log_path = p / "config.json", p / LOG_NAME
        if not cfg_path.exists() or not log_path.exists():
            raise FileNotFoundError(f"{p} is not a run directory with transitions: it needs config.json and "
                                    f"{LOG_NAME} (a hiril.train run without --no-transitions, or a learner's)")
        run = cls(p, json.loads(cfg_path.read_text()))
        dec = Decoder(TransitionMessage)
        for _, payload in read_records(log_path):
            m = dec.decode(payload)
            if isinstance(m, Rejected):
                run.rejected += 1
            elif isinstance(m, Transition):
                steps = run.episodes.setdefault((m.worker, m.episode), [])
                if steps and m.step <= steps[-1].step:
                    continue  # a re-send after a restart (the learner keeps the first)
                steps.append(m)
        return run

    def steps(self, worker: str, episode: int) -> list[Transition]:
        try:
            return self.episodes[(worker, episode)]
        except KeyError:
            raise KeyError(f"{self.path} logs no episode {episode} of worker {worker!r}") from None

    def takeovers(self) -> list[Takeover]:
        """Every takeover of the run, in (worker, episode, step) order, numbered from 0."""
        out: list[Takeover] = []
        for (worker, episode), steps in sorted(self.episodes.items()):
            i = 0
            while i < len(steps):
                if not steps[i].delta:
                    i += 1
                    continue
                j = i
                while j + 1 < len(steps) and steps[j + 1].delta and steps[j + 1].step == steps[j].step + 1:
                    j += 1
                first = steps[i]
                out.append(Takeover(len(out), worker, episode, first.step, j - i + 1, first.source, first.station,
                                    float(first.du_rl), _outcome(steps, j), len(steps)))
                i = j + 1
        return out

    def seed_of(self, worker: str, seeds: dict[str, int] | None = None) -> int:
        """The reset seed of ``worker`` (see the module docstring); KeyError saying what to pass when unknown."""
        if seeds and worker in seeds:
            return int(seeds[worker])
        base = int(self.config.get("seed", 0))
        if worker == "" and self.config.get("runtime", "embedded") != "distributed":
            return base
        m = _UP_WORKER.match(worker)
        if m and "up" in self.config:
            return base + int(m.group(1))
        raise KeyError(f"the seed of worker {worker!r} is not in {self.path}/config.json (not an embedded run's "
                       f"nor a hiril.up sim-<i>): this worker's episodes cannot be replayed")


def _outcome(steps: list[Transition], j: int) -> str:
    """How the takeover whose last step is steps[j] ended (see :data:`OUTCOMES`)."""
    for k in range(j, min(j + COLLISION_GRACE_STEPS + 1, len(steps))):
        if steps[k].info.get("collision"):
            return "collision"
    last = steps[j]
    if last.terminated or last.truncated:
        info = last.info
        return "off_road" if info.get("off_road") else "success" if info.get("success") else "timeout"
    return "handed_back" if j + 1 < len(steps) else "log_ends"


@dataclass
class Replayed:
    """An episode driven again: one scene per state s_0 .. s_T and how the replay compared to the log."""

    scenes: list[dict[str, Any]]
    seed: int
    checked: int
    """Steps compared with the log."""
    mismatches: list[dict[str, Any]]
    """The steps that differ: {step, what: [field, ...], obs_max_abs}; empty when the replay is exact."""

    @property
    def exact(self) -> bool:
        return not self.mismatches


def env_options(config: dict[str, Any]) -> dict[str, Any]:
    """DriveEnv's arguments for a run's config.json (scenario, obs, time limit, the observation options)."""
    from hiril.env import EnvConfig

    return {"scenario": str(config.get("scenario", "0")), "obs": str(config.get("obs", "kinematic")),
            "time_limit_s": config.get("time_limit_s"),
            "config": EnvConfig(obs_gaps=bool(config.get("obs_gaps", EnvConfig.obs_gaps)),
                                obs_slots=str(config.get("obs_slots", EnvConfig.obs_slots)))}


def replay_episode(run: RunLog, worker: str, episode: int, env: Any | None = None,
                   seeds: dict[str, int] | None = None) -> Replayed:
    """Drive a fresh env (``env``: one of this run's options, reused; None: a new one, closed after) with
    the episode's seed through its logged actions, comparing every step with the log."""
    steps = run.steps(worker, episode)
    if steps[0].step != 0:
        raise ValueError(f"the log of episode {episode} of {worker!r} starts at step {steps[0].step}, not 0: "
                         "it cannot be replayed from its reset")
    seed = episode_seed(run.seed_of(worker, seeds), episode)
    own = env is None
    if own:
        from hiril.env import DriveEnv

        env = DriveEnv(**env_options(run.config))
    try:
        view_cfg = run.config.get("view") or {}
        rng = view_cfg.get("sensor_range")
        space = env.observation_space
        view = TrainingView(tuple(rng) if rng is not None else None, float(view_cfg.get("obs_noise", 0.0)), 0,
                            space.low, space.high, kinematic=env.obs_mode == "kinematic")
        obs, _ = env.reset(seed=seed)
        view.reset(seed)
        obs = view(obs)
        scenes = [env.scene().to_dict()]
        bad: list[dict[str, Any]] = []
        for t, tr in enumerate(steps):
            if tr.step != t:
                bad.append({"step": t, "what": ["missing"], "obs_max_abs": math.nan})
                break
            what, diff = [], _max_abs(obs, tr.obs, tr.obs_shape)
            if diff != 0.0:
                what.append("obs")
            nxt, reward, terminated, truncated, info = env.step(np.asarray(tr.action, dtype=np.float32))
            nxt = view(nxt)
            nd = _max_abs(nxt, tr.next_obs, tr.obs_shape)
            if nd != 0.0:
                what.append("next_obs")
            if float(reward) != tr.reward:
                what.append("reward")
            if bool(terminated) != tr.terminated or bool(truncated) != tr.truncated:
                what.append("done")
            if step_info(info) != tr.info:
                what.append("info")
            if what:
                bad.append({"step": t, "what": what, "obs_max_abs": max(diff, nd)})
            scenes.append(env.scene().to_dict())
            obs = nxt
            if terminated or truncated:
                break
        return Replayed(scenes, seed, len(steps), bad)
    finally:
        if own:
            env.close()


def _max_abs(obs: np.ndarray, logged: bytes, shape: list[int]) -> float:
    """max |obs - logged| over the float32 values (0.0 exactly when the bytes agree)."""
    mine = np.ascontiguousarray(obs, dtype="<f4")
    if mine.tobytes() == logged:
        return 0.0
    theirs = obs_from_bytes(logged, shape)
    if theirs.shape != mine.shape:
        return math.inf
    return float(np.max(np.abs(mine.astype(np.float64) - theirs)))

