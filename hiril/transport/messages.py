"""Typed, versioned wire messages (msgspec Structs, MessagePack on the wire).

Every message is a tagged Struct: the MessagePack map carries ``"t"`` (the message
type tag), ``"schema"`` (the minor schema version, :data:`SCHEMA_VERSION`) and
``"sender"`` (the id of the publishing process) besides its own fields. Receivers
decode with :mod:`hiril.transport.codec`, which also validates values.

Units: times are ``*_ns`` integers (sender's ``time.time_ns()``, for latency
diagnostics only; no decision depends on a remote clock), durations ``*_ms``.
Actions are ``[steer, accel]`` floats in ``[-1, 1]``. Observations travel as
little-endian float32 bytes plus their shape.
"""

from __future__ import annotations

from typing import Any, Literal

import msgspec
import numpy as np

from hiril.checks import ACTION_DIM  # noqa: F401 - part of the message contract: [steer, accel]

SCHEMA_VERSION = 2
"""Minor schema version carried in every message; receivers reject any other value."""

ControlSource = Literal["rl", "human", "fallback"]
"""Who produced the action a worker applies: the actor, an operator station, or the safe fallback."""

RevokeReason = Literal["silence", "liveliness", "preempted", "handback", "deadman", "released"]
"""Why a lease ended; see docs/protocol.md, "Takeover state machine"."""


class Message(msgspec.Struct, tag_field="t", kw_only=True, frozen=True):
    """Header shared by every message."""

    sender: str
    """Id of the publishing process (worker id, station id, gate id, learner id)."""
    schema: int = SCHEMA_VERSION
    """Minor schema version; must equal SCHEMA_VERSION on receipt."""


# --- simulator worker <-> gate ------------------------------------------------------


class StepObs(Message, tag="step_obs"):
    """A sim worker's state after a reset (step == 0) or a step; key sim/<worker>/obs."""

    episode: int
    """Episode index of this worker, from 0."""
    step: int
    """Steps taken in this episode (0 right after reset)."""
    obs: bytes
    """Flat observation s_t, float32 little-endian, ``prod(obs_shape)`` values."""
    obs_shape: list[int]
    """Shape of the observation, e.g. [64] (kinematic) or [6, 16, 16] (bev)."""
    reward: float = 0.0
    """r_t of the step that led here (0.0 after reset)."""
    terminated: bool = False
    """Episode ended by the task (goal, collision, lane departure)."""
    truncated: bool = False
    """Episode cut (time limit, worker restart)."""
    scene: dict[str, Any] = {}
    """``hiril.env.Scene.to_dict()``: ego, other vehicles, lanes, for drawing."""
    info: dict[str, Any] = {}
    """Env info of the step (distance, success, collision, off_road, ...)."""
    action_seq: int = -1
    """``seq`` of the ActionCmd that produced this step (-1 after reset)."""
    applied: list[float] = []
    """When ActionCmd updates changed the input within the step (a person driving, paced):
    the time-weighted mean [steer, accel] the ego was driven with, which the transition
    records as its action; empty when the command's action was applied for the whole step."""
    local: bool = False
    """The worker computes a_RL and DU itself (``hiril.sim --inference local``): the gate decides
    for it only on the steps whose StepObs carries a proposal (``a_rl``), its takeover requests;
    every other step arrives as a Transition on sim/<worker>/steps."""
    a_rl: list[float] = []
    """Local inference: the worker's a_RL for this step, which makes this StepObs a takeover
    request (its DU exceeds tau_risk, its takeover is within the minimum hold, or a station or
    the fallback drove its previous step); empty: no request."""
    du_rl: float = 0.0
    """Local inference: DU(s, a_RL) of the proposal (the priority of the takeover it asks for)."""
    delta: bool = False
    """Local inference: Eq. (23) with the minimum hold, as the worker decided it: a human should
    drive. False with a proposal: the previous step was not the policy's, so the gate releases."""
    weight_version: int = 0
    """Local inference: the weights version of the proposal."""
    ahead: bool = False
    """Local inference: ``delta`` comes from the look-ahead alone (a predicted collision, DU under
    tau; hiril.gate.decision.GateDecision.ahead): the TakeoverRequest's reason."""
    view: bool = False
    """Local inference: a copy of a step the policy drove, with its proposal and scene, for the
    operator's view of a watched worker (the gate rolls the Intention from it and decides nothing)."""
    t_ns: int = 0
    """Sender's time.time_ns() when published."""


class ActionCmd(Message, tag="action_cmd"):
    """The action a worker must apply next; key sim/<worker>/cmd."""

    episode: int
    """Episode the command is for; a worker ignores commands for another episode."""
    step: int
    """Step of the StepObs this command answers."""
    seq: int
    """Gate's command counter for this worker (echoed back in StepObs.action_seq)."""
    action: list[float]
    """[steer, accel] in [-1, 1]."""
    source: ControlSource = "rl"
    """Who produced the action."""
    station: str = ""
    """Station id when source == "human", else ""."""
    epoch: int = 0
    """Lease epoch of that station (0 when not human)."""
    weight_version: int = 0
    """Actor/critic weights version the gate used for a_RL."""
    paced: bool = False
    """True while a person holds control: the worker steps at wall-clock pace."""
    reset: bool = False
    """True: ignore ``action``, reset the env to episode ``episode`` and publish its StepObs step 0."""
    scene: bool = False
    """True: put the full ``scene`` in the StepObs this command produces (the gate sets it
    while a takeover is pending or held, so stations see every step)."""
    update: bool = False
    """True: a fresher input of the same person for the step already commanded (same
    ``episode``, ``step``, ``seq``, ``station``, ``epoch``), sent by the gate the moment the
    station's input arrives; a paced worker applies it from that moment of the step on
    (late binding, docs/protocol.md). Ignored by a worker that already stepped."""
    t_ns: int = 0
    """Sender's time.time_ns() when published."""


# --- takeover arbitration: gate <-> stations ----------------------------------------


class TakeoverRequest(Message, tag="takeover_request"):
    """Gate wants a human on ``worker``; key takeover/request (broadcast, informational).

    Stations do not claim a request: the gate assigns it (LeaseGrant)."""

    worker: str
    """Worker that needs an operator."""
    request_id: int
    """Gate's request counter."""
    du: float
    """DU(s, a_RL) that triggered it (dimensionless, >= 0)."""
    tau: float
    """The risk threshold tau_risk in force (Eq. (23))."""
    reason: str = ""
    """Why (hiril.gate.decision.TAKEOVER_REASONS): ``risk`` (Eq. (23): the score over tau),
    ``lookahead`` (the policy's rolled path ends in a collision, the score under tau;
    ``--lookahead-steps``), ``monitor`` (IARL: the operator's own danger judgement); empty from a
    gate that predates the field."""
    t_ns: int = 0


class LeaseGrant(Message, tag="lease_grant"):
    """``station`` now holds ``worker`` under ``epoch``; key station/<station>/lease."""

    station: str
    worker: str
    epoch: int
    """Lease epoch; every OperatorInput for this lease must carry it."""
    request_id: int
    du: float
    """DU(s, a_RL) of the request (priority it was served with)."""
    lease_timeout_ms: float
    """The gate revokes after this much input silence (default 200 ms)."""
    min_input_hz: float
    """Send OperatorInput at least this often (default 20 Hz)."""
    preempted_from: str = ""
    """Previous holder when this grant is the result of a preemption."""
    reason: str = ""
    """Why the worker's takeover was asked for (TakeoverRequest.reason)."""
    t_ns: int = 0


class LeaseRevoke(Message, tag="lease_revoke"):
    """The lease (station, worker, epoch) ended; key station/<station>/lease."""

    station: str
    worker: str
    epoch: int
    reason: RevokeReason
    t_ns: int = 0


class Preemption(Message, tag="preemption"):
    """``worker`` moved from ``from_station`` to ``to_station``; sent to BOTH stations' lease keys."""

    worker: str
    from_station: str
    to_station: str
    old_epoch: int
    new_epoch: int
    t_ns: int = 0


LeaseNotice = LeaseGrant | LeaseRevoke | Preemption
"""What arrives on station/<station>/lease."""


class OperatorInput(Message, tag="operator_input"):
    """A station's control input, also its lease heartbeat; key station/<station>/input.

    Send at >= min_input_hz while holding a lease, even when nothing changes."""

    worker: str
    epoch: int
    """Epoch from the LeaseGrant; stale epochs are dropped."""
    seq: int
    """Station's input counter (monotonic per station)."""
    action: list[float]
    """[steer, accel] in [-1, 1]."""
    active: bool = True
    """Dead-man: True only while the operator holds a key/button; False keeps the
    lease alive but the fallback drives (revoked after the dead-man grace)."""
    step: int = -1
    """StepObs ``step`` this action was computed for (-1: not tied to a step, e.g. a
    person's console). A simulated station sets it; the gate then waits for an input
    computed for the worker's current step instead of applying a stale one."""
    t_ns: int = 0


class Handback(Message, tag="handback"):
    """Station gives ``worker`` back to the RL agent; key station/<station>/input."""

    worker: str
    epoch: int
    t_ns: int = 0


class PreemptRequest(Message, tag="preempt_request"):
    """Station asks to take ``worker`` from its holder; key station/<station>/input.

    Granted only when the requester is free and its rank is higher than the holder's."""

    worker: str
    t_ns: int = 0


StationMessage = OperatorInput | Handback | PreemptRequest
"""What arrives on station/<station>/input."""


class StationStatus(Message, tag="station_status"):
    """Station heartbeat (>= 2 Hz suggested); key station/<station>/status."""

    operator: str
    """Operator's name as shown in the roster."""
    kind: Literal["human", "expert", "erroneous", "novice"] = "human"
    """Person at a console, or a simulated operator type."""
    ready: bool = True
    """True when it may be assigned takeovers."""
    rank: int = 0
    """Preemption rank: a higher rank may preempt a lower one."""
    watch: str = ""
    """Worker whose view the station shows now ("" = none): the gate sends that worker's
    Intention (a console sets it; simulated operators leave it empty)."""
    t_ns: int = 0


class Intention(Message, tag="intention"):
    """What the policy would drive next, for the operator's view; key intention/<worker>.

    The gate rolls a_RL forward from the worker's state of ``step`` (hiril.gate.intention):
    ``path`` are the ego centres at 0, dt, 2 dt, ... s ahead (point 0 = now), world frame, and
    ``du`` the DU of the policy's state-action pair at the points ``du_at`` (0 = the gate's own
    DU(s, a_RL) of this step). Only for workers a station watches (StationStatus.watch)."""

    worker: str
    episode: int
    step: int
    """The StepObs step the path starts from."""
    dt: float
    """Seconds between path points (the env's step length)."""
    path: list[list[float]]
    """[[x, y], ...] metres, world frame (the scene's), 1-256 points."""
    du: list[float]
    """DU (>= 0) at the points ``du_at``."""
    du_at: list[int]
    """Indices into ``path``, strictly increasing, the first 0."""
    tau: float
    """The gate's tau_risk now (Eq. (23)): where DU switches to a takeover."""
    every: int = 1
    """The policy chose its action every ``every`` points and held it in between."""
    end: Literal["horizon", "off_road", "goal"] = "horizon"
    """Why the path stops: its horizon, the ego left the road, it crossed the goal line (hiril.gate.intention.ENDS)."""
    weight_version: int = 0
    t_ns: int = 0


# --- gate -> learner, learner -> gate ----------------------------------------------


class Transition(Message, tag="transition"):
    """One labelled step: Eq. (24) zeta = (s, a, r, s', DU, Delta) plus the labels
    a_RL, a_H, DU(s,a_H), worker, station, weight version; key transitions/<worker>."""

    worker: str
    episode: int
    step: int
    """Step index t of s_t within the episode."""
    obs: bytes
    """s_t, float32 bytes of shape obs_shape."""
    next_obs: bytes
    """s_{t+1}, float32 bytes of shape obs_shape."""
    obs_shape: list[int]
    action: list[float]
    """a_t actually applied, Eq. (22)."""
    action_rl: list[float]
    """a_RL, the actor's proposal (with exploration noise)."""
    action_h: list[float] | None
    """a_H when a station or the fallback drove, else None."""
    reward: float
    """r_t from the env."""
    reward_shaped: float
    """r_t^shape, Eq. (25): r_t + r_p at takeover onset."""
    terminated: bool
    truncated: bool
    du_rl: float
    """DU(s_t, a_RL), Eq. (16)."""
    du_h: float | None
    """DU(s_t, a_H) when a_H exists, else None (used by Eq. (28))."""
    delta: int
    """Delta_t of Eq. (23): 1 when the human action was applied, else 0."""
    source: ControlSource
    station: str = ""
    """Station id that drove (source == "human"), else ""."""
    weight_version: int = 0
    info: dict[str, Any] = {}
    """The env's step info for s_{t+1} (distance_travelled, success, collision,
    off_road, timeout): what hiril.metrics.EpisodeRecorder needs."""
    t_ns: int = 0
    lookahead: bool | None = None
    """Whether the look-ahead takeover alone gave this step to the operator (a predicted collision
    with DU under tau: hiril.gate.decision ``GateDecision.ahead``); None where the look-ahead is
    off. The learner counts them into episodes.jsonl's ``extra.lookahead_steps``, as hiril.train does."""


class EpisodeAbort(Message, tag="episode_abort"):
    """Worker ``worker`` vanished mid-episode; key transitions/<worker>.

    The episode ends as truncated after ``steps`` delivered transitions; the step in
    flight (no s_{t+1}) is not a transition and is not sent."""

    worker: str
    episode: int
    steps: int
    """Transitions of this episode delivered before the abort."""
    reason: str = "worker_lost"
    t_ns: int = 0


TransitionMessage = Transition | EpisodeAbort
"""What arrives on transitions/<worker>."""


MAX_BATCH_STEPS = 1024
"""Most Transitions one StepBatch may carry (a worker's whole unacknowledged window fits)."""


class StepBatch(Message, tag="step_batch"):
    """Local inference: consecutive Transitions of one worker, oldest first, in one message; key
    sim/<worker>/steps. A worker sends its policy's steps in batches (``hiril.sim --batch-steps``,
    ``--batch-ms``) so that neither it nor the gate pays a message per step; every item is
    validated as a Transition of its own, and its ``sender`` must be the batch's."""

    items: list[Transition]
    t_ns: int = 0


StepsMessage = Transition | StepBatch
"""What arrives on sim/<worker>/steps (a single Transition: a batch of one, as older workers send)."""


class WeightsMeta(Message, tag="weights_meta"):
    """A new weights version is available at weights/blob; key weights/meta."""

    version: int
    sha256: str
    """Hex sha256 of the blob bytes."""
    nbytes: int
    learner_step: int = 0
    """Gradient updates done when this version was made."""
    t_ns: int = 0


class LearnerProgress(Message, tag="learner_progress"):
    """How far the learner's updates are behind the transitions it holds; key learner/progress.

    The rate limiter of the update-to-data ratio (Reverb's SampleToInsertRatio idea): while
    ``limit`` is true the gate takes no further steps from the policy (a person's paced steps
    go on), so producers wait for the learner instead of the ratio drifting. ``done``: the
    run reached its episode count; the gate starts no more steps."""

    received: int
    """Transitions received (and logged)."""
    updates: int
    """Gradient updates made."""
    behind: float
    """Transitions not yet covered by updates at the configured ratio:
    max(0, received - learning_starts) - updates / utd (0 when utd = 0)."""
    limit: bool = False
    """behind > the learner's --utd-slack: the gate holds the policy's steps."""
    done: bool = False
    """The run finished (--episodes reached)."""
    t_ns: int = 0


class TauState(Message, tag="tau_state"):
    """The gate's takeover rule for workers that infer locally; key tau, at most every
    ``--tau-every-ms`` while such a worker is joined, and at once when ``hold`` changes.

    The gate stays the authority: its threshold counts every worker's steps (Eq. (23) with the
    budget rule, hiril.gate.intervention.RiskThreshold). A worker takes ``log_tau``/``steps``
    and re-applies its own steps that ``workers`` says the gate has not counted yet, so that
    with one worker it decides exactly as the embedded loop does."""

    tau: float
    """tau_risk in force at the gate now."""
    log_tau: float
    """The budget rule's state (RiskThreshold.state_dict): log tau ..."""
    steps: int
    """... and the steps it has counted, all workers together."""
    hold: Literal["", "utd", "done"] = ""
    """Why the policy's steps wait: "utd" (the learner is behind, LearnerProgress.limit), "done"
    (the run reached its episodes), "" (they go on)."""
    workers: dict[str, list[int]] = {}
    """worker -> [episode, counted, relayed]: the last step of ``episode`` the threshold has
    counted, and the last one the gate has taken for shipping to the learner (-1: none); a worker
    re-sends its Transitions after ``relayed``."""
    spec: dict[str, Any] = {}
    """What a worker needs to build the gate's agent and rule: ``algo``, ``seed`` (of the
    version-0 networks), ``explore``, ``agent`` (AgentOptions fields), ``intervention``
    (InterventionConfig fields)."""
    weight_version: int = 0
    """The gate's weights version (informational)."""
    shard: str = "*"
    """The gate's ``--workers`` pattern (hiril.transport.keys.in_shard): a worker follows only the
    TauState of the gate whose shard holds it, so that sharded gates (one per site) each serve their
    own local workers on the one ``tau`` key."""
    watch: list[str] = []
    """Local workers a station shows now: each sends a ``view`` StepObs of a step the policy drove
    at most ``view_hz`` times a second, so that the gate can draw the console's Intention."""
    view_hz: float = 0.0
    """The rate of those views (the gate's --intention-hz; 0: the gate draws no intention)."""
    t_ns: int = 0


class Metrics(Message, tag="metrics"):
    """Namespaced scalar metrics (``train/``, ``rollout/``, ``human/``, ``transport/``...)."""

    role: str
    values: dict[str, float]
    step: int = 0
    t_ns: int = 0


class StationEntry(msgspec.Struct, frozen=True, kw_only=True):
    """One station in the Roster."""

    station: str
    operator: str = ""
    kind: str = "human"
    ready: bool = True
    worker: str = ""
    """Worker it holds, or "" when free."""
    epoch: int = 0


class Roster(Message, tag="roster"):
    """Stations, leases and pending takeovers, published by the gate; key roster."""

    stations: list[StationEntry]
    workers: list[str]
    """Live sim workers."""
    pending: list[str] = []
    """Workers waiting for a station, highest DU first."""
    fallback: list[str] = []
    """Workers currently driven by the safe fallback."""
    tau: float = -1.0
    """The gate's tau_risk (Eq. (23)), for DU gauges; -1 = not given (older gates)."""
    t_ns: int = 0


ANY_MESSAGE = (
    StepObs | ActionCmd | TakeoverRequest | LeaseGrant | LeaseRevoke | Preemption
    | OperatorInput | Handback | PreemptRequest | StationStatus | Transition | EpisodeAbort
    | WeightsMeta | LearnerProgress | Metrics | Roster | Intention
)
"""Union of every message type (decoding an unknown key)."""


def obs_to_bytes(obs: np.ndarray) -> tuple[bytes, list[int]]:
    """(float32 little-endian bytes, shape) of an observation array."""
    arr = np.ascontiguousarray(obs, dtype="<f4")
    return arr.tobytes(), [int(d) for d in arr.shape]


def obs_from_bytes(data: bytes, shape: list[int]) -> np.ndarray:
    """float32 array of ``shape`` from ``obs_to_bytes`` output (read-only view)."""
    n = int(np.prod(shape)) if shape else 1
    if len(data) != 4 * n:
        raise ValueError(f"observation has {len(data)} bytes but shape {shape} needs {4 * n}")
    return np.frombuffer(data, dtype="<f4").reshape(shape)
