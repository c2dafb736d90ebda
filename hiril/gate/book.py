"""Per-worker bookkeeping of the gate service (pure: no Zenoh, no torch).

A worker is in one of three states:

* ``decide``    the gate holds its StepObs s_t and owes it an ActionCmd;
* ``inflight``  an ActionCmd for s_t is out; the StepObs of s_{t+1} that echoes its
                ``seq`` completes the Eq. (24) transition;
* ``resetting`` a reset command is out; the StepObs of step 0 of ``episode`` starts it;
* ``local``     (a worker that infers locally, hiril.gate.local) it steps on its own and sends
                Transitions; a takeover request puts it in ``decide``, the answer in ``inflight``
                until the Transition of that step arrives.

:func:`make_transition` builds the labelled Transition message from the step that was
in flight and the StepObs that answered it, with the Eq. (25) onset shaping from the
worker's :class:`~hiril.gate.intervention.EpisodeInterventions`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hiril.gate.intervention import EpisodeInterventions, InterventionConfig
from hiril.transport.messages import StepObs, Transition


@dataclass
class Proposal:
    """The gate's a_RL for the worker's current s_t."""

    a_rl: np.ndarray  # [A] float32, Eq. (21) with exploration noise
    du_rl: float  # DU(s_t, a_RL) (hiril) / return variance (hula) / 0
    delta: bool  # Delta of Eq. (23) (with the minimum hold): a human should drive this step
    weight_version: int
    ahead: bool = False  # Delta comes from the look-ahead alone (GateDecision.ahead)

    @classmethod
    def of(cls, d: Any, i: int, weight_version: int) -> Proposal:
        """Row ``i`` of a hiril.gate.decision.GateDecision ``d``, made with weights ``weight_version``."""
        return cls(d.a_rl[i], float(d.du_rl[i]), bool(d.delta[i]), weight_version,
                   ahead=d.ahead is not None and bool(d.ahead[i]))


@dataclass
class InFlight:
    """The step whose ActionCmd is out."""

    seq: int
    step: int
    obs: bytes
    obs_shape: list[int]
    action: list[float]  # a_t applied, Eq. (22)
    a_rl: list[float]
    a_h: list[float] | None
    du_rl: float
    du_h: float | None
    delta: int
    source: str  # "rl" | "human" | "fallback"
    station: str
    weight_version: int
    sent: float = field(default_factory=time.monotonic)
    paced: bool = False  # a person drives at wall-clock pace: fresher inputs go out as updates
    forwarded: list[float] | None = None  # the last input sent for this step (command or update)
    lookahead: bool | None = None  # the look-ahead alone gave this step to the operator (None: it is off)


@dataclass
class WorkerBook:
    worker: str
    episode: int
    intervention: InterventionConfig
    state: str = "resetting"
    obs_msg: StepObs | None = None
    obs: np.ndarray | None = None  # s_t as float32 [*obs_shape]
    proposal: Proposal | None = None
    inflight: InFlight | None = None
    delivered: int = 0  # transitions of this episode sent to the learner
    seq: int = 0
    reset_sent: float = 0.0
    road: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    """The worker's observation layout and ego model (its step-0 scene's "env"), for the intention."""
    intention_at: float = -1e9  # time.monotonic() of the last intention computed for this worker
    intention_step: tuple[int, int] = (-1, -1)  # (episode, step) it was computed for
    local: bool = False
    """The worker infers locally (hiril.gate.local): the gate decides only its takeover requests."""
    relayed: int = -1  # local: the last step of this episode taken for shipping (its Transition)
    counted: int = -1  # local: the last step of this episode the budget rule has counted
    early: tuple[StepObs, np.ndarray] | None = None
    """local: a takeover request of step t + 1 that came before the Transition of the decided step
    t (the request is sent express, the Transitions batched: it can overtake it), held until that
    Transition is in; without it the request would wait for the worker's re-publish (--republish-s)."""
    takeovers: EpisodeInterventions = field(init=False)

    def __post_init__(self) -> None:
        self.takeovers = EpisodeInterventions(self.intervention)

    @property
    def step(self) -> int:
        return self.obs_msg.step if self.obs_msg is not None else -1

    def start_episode(self, episode: int) -> None:
        """Expect step 0 of ``episode`` (after sending a reset)."""
        self.episode, self.state, self.delivered, self.relayed, self.counted = episode, "resetting", 0, -1, -1
        self.obs_msg = self.obs = self.proposal = self.inflight = self.early = None
        self.takeovers.reset()
        self.reset_sent = time.monotonic()

    def take_obs(self, msg: StepObs, obs: np.ndarray) -> None:
        """s_t arrived: the gate owes it an action."""
        if msg.step == 0 and "road" in msg.scene:
            self.road = msg.scene["road"]
            self.env = msg.scene.get("env", {})
        self.obs_msg, self.obs, self.proposal, self.inflight, self.state = msg, obs, None, None, "decide"

    def scene_dict(self) -> dict[str, Any]:
        """The current scene with the episode's road filled in (for Scene.from_dict)."""
        assert self.obs_msg is not None
        return {**self.obs_msg.scene, "road": self.road}

    def answers(self, msg: StepObs) -> bool:
        """Whether ``msg`` is the s_{t+1} produced by the command in flight."""
        f = self.inflight
        return (self.state == "inflight" and f is not None and msg.episode == self.episode
                and msg.step == f.step + 1 and msg.action_seq == f.seq)

    def is_repeat_of_inflight(self, msg: StepObs) -> bool:
        """The worker re-published s_t: the command may have been lost (resend it)."""
        f = self.inflight
        return self.state == "inflight" and f is not None and msg.episode == self.episode and msg.step == f.step


def make_transition(sender: str, book: WorkerBook, nxt: StepObs) -> Transition:
    """The labelled Eq. (24) tuple for the step in flight, completed by s_{t+1} = ``nxt``."""
    f = book.inflight
    assert f is not None
    rec = book.takeovers.record(bool(f.delta), float(nxt.reward))  # Eq. (25) onset shaping
    action, a_h = f.action, f.a_h
    if nxt.applied and f.a_h is not None:  # the person's inputs changed within the step (late binding):
        action = a_h = list(nxt.applied)  # record what the ego was driven with (time-weighted mean)
    return Transition(
        sender=sender, worker=book.worker, episode=book.episode, step=f.step, obs=f.obs, next_obs=nxt.obs,
        obs_shape=f.obs_shape, action=action, action_rl=f.a_rl, action_h=a_h, reward=float(nxt.reward),
        reward_shaped=rec.reward_shaped, terminated=nxt.terminated, truncated=nxt.truncated, du_rl=f.du_rl,
        du_h=f.du_h, delta=f.delta, source=f.source, station=f.station,  # type: ignore[arg-type]
        weight_version=f.weight_version, info=dict(nxt.info), t_ns=time.time_ns(), lookahead=f.lookahead)
