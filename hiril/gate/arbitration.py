"""Takeover arbitration: which operator station drives which worker (pure, no I/O).

The gate is the only arbiter. It owns one :class:`Arbiter`, feeds it what arrives
(takeover needs, station status/liveliness, operator inputs) and the passage of time
(:meth:`Arbiter.tick`), and turns the returned events into lease messages. Time comes
from an injected clock (seconds, monotonic), so every rule is tested on a fake clock.

Rules (docs/protocol.md, "Takeover state machine"):

- A lease binds one station to one worker under an epoch (per worker, +1 per grant).
  Inputs must carry the lease's epoch; inputs for an ended lease -> STALE_EPOCH,
  inputs for a worker the station does not hold -> NOT_HOLDER. Neither is applied.
- The holder must send input at >= min_input_hz; after lease_timeout_s of silence,
  or when its liveliness token disappears, the lease is revoked and the worker goes
  back to the pending queue (reassigned, or the fallback drives).
- Several pending takeovers are served highest DU(s, a_RL) first (ties: oldest).
- A pending worker waits (the simulation pauses) up to max_wait_s; then the safe
  fallback drives it (counted) until a station is assigned or the gate releases it.
- Preemption is explicit: a free, ready station of strictly higher rank may take a
  worker from its holder; both stations are told (Preempted event).
"""

from __future__ import annotations

import enum
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hiril.checks import Reject, check_action

SAFE_FALLBACK_ACTION: tuple[float, float] = (0.0, -1.0)
"""Default fallback: wheel straight, full brake. At the task's 3-10 m/s the ego stops
within a few metres; the gate may substitute a lane-keeping braking controller."""


@dataclass(frozen=True)
class ArbitrationConfig:
    """Timing rules of the takeover protocol."""

    lease_timeout_s: float = 0.2
    """Revoke a lease after this much input silence (s)."""
    min_input_hz: float = 20.0
    """Input/heartbeat rate a holder must keep (Hz); told to stations in LeaseGrant."""
    max_wait_s: float = 1.0
    """A pending takeover waits this long for a free station before the fallback drives (s)."""
    deadman_grace_s: float = 1.0
    """Revoke a lease whose inputs say active=False for this long (s)."""
    station_timeout_s: float = 2.0
    """A station with no StationStatus/input for this long is not assigned new takeovers (s)."""
    allow_preemption: bool = True
    """Honour PreemptRequest from a higher-rank station."""

    def __post_init__(self) -> None:
        for name in ("lease_timeout_s", "min_input_hz", "deadman_grace_s", "station_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ArbitrationConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.max_wait_s < 0:
            raise ValueError(f"ArbitrationConfig.max_wait_s must be >= 0 (0 = fallback at once), got {self.max_wait_s}")
        if self.lease_timeout_s < 2.0 / self.min_input_hz:
            raise ValueError(
                f"lease_timeout_s={self.lease_timeout_s} is shorter than two input periods at "
                f"min_input_hz={self.min_input_hz}; raise lease_timeout_s or min_input_hz"
            )


class Source(str, enum.Enum):
    """Who drives a worker this step."""

    RL = "rl"
    """The actor's a_RL."""
    HUMAN = "human"
    """The lease holder's latest active input."""
    WAITING = "waiting"
    """Nobody yet: the worker pauses (pending, or lease granted but no input yet)."""
    FALLBACK = "fallback"
    """The safe fallback (waited > max_wait_s, or the holder's dead-man is released)."""


@dataclass(frozen=True)
class Control:
    source: Source
    action: tuple[float, float] | None = None
    """The holder's action when source is HUMAN, SAFE_FALLBACK_ACTION when FALLBACK, else None."""
    station: str = ""
    epoch: int = 0


@dataclass(frozen=True)
class Granted:
    station: str
    worker: str
    epoch: int
    request_id: int
    du: float
    preempted_from: str = ""


@dataclass(frozen=True)
class Revoked:
    station: str
    worker: str
    epoch: int
    reason: str
    """One of messages.RevokeReason: silence, liveliness, preempted, handback, deadman, released."""


@dataclass(frozen=True)
class Preempted:
    """Tell both ``from_station`` and ``to_station``."""

    worker: str
    from_station: str
    to_station: str
    old_epoch: int
    new_epoch: int


@dataclass(frozen=True)
class Queued:
    worker: str
    request_id: int
    du: float


@dataclass(frozen=True)
class FallbackEngaged:
    worker: str
    request_id: int
    waited_s: float


Event = Granted | Revoked | Preempted | Queued | FallbackEngaged


@dataclass
class _Station:
    operator: str
    ready: bool
    rank: int
    last_seen: float
    idle_since: float
    suspect: bool = False
    worker: str | None = None


@dataclass
class _Lease:
    station: str
    epoch: int
    request_id: int
    du: float
    since: float
    last_input: float
    action: tuple[float, float] | None = None
    inactive_since: float | None = None


@dataclass
class _Pending:
    request_id: int
    du: float
    since: float
    fallback: bool = False


@dataclass
class ArbitrationStats:
    grants: int = 0
    preemptions: int = 0
    fallback_engagements: int = 0
    human_steps: int = 0
    fallback_steps: int = 0
    wait_steps: int = 0
    revocations: dict[str, int] = field(default_factory=dict)

    def as_metrics(self, prefix: str = "human/") -> dict[str, float]:
        out = {prefix + k: float(v) for k, v in vars(self).items() if isinstance(v, int)}
        out.update({f"{prefix}revoked/{r}": float(n) for r, n in self.revocations.items()})
        return out


class Arbiter:
    """The gate's takeover state machine. Not thread-safe: call from one thread."""

    def __init__(self, config: ArbitrationConfig, clock: Callable[[], float],
                 fallback_action: Sequence[float] = SAFE_FALLBACK_ACTION) -> None:
        if not isinstance(config, ArbitrationConfig):
            raise TypeError(f"config must be an ArbitrationConfig, got {type(config).__name__}")
        if check_action(fallback_action, "fallback_action") is not None:
            raise ValueError(f"fallback_action {fallback_action} must be 2 finite floats in [-1, 1]")
        self.config = config
        self._clock = clock
        self._fallback = (float(fallback_action[0]), float(fallback_action[1]))
        self._stations: dict[str, _Station] = {}
        self._leases: dict[str, _Lease] = {}
        self._pending: dict[str, _Pending] = {}
        self._epochs: dict[str, int] = {}
        self._past: OrderedDict[tuple[str, int], str] = OrderedDict()  # (worker, epoch) -> station
        self._next_request = 0
        self.stats = ArbitrationStats()

    # -- inputs from the gate's own decisions ------------------------------------------
    def request(self, worker: str, du: float) -> list[Event]:
        """The gate wants a human on ``worker`` (DU(s, a_RL) > tau_risk, Eq. (23))."""
        if worker in self._leases:
            return []
        if worker in self._pending:
            self._pending[worker].du = float(du)
            return []
        self._next_request += 1
        self._pending[worker] = _Pending(self._next_request, float(du), self._clock())
        events = self._assign()
        if worker in self._pending:
            events.append(Queued(worker, self._next_request, float(du)))
        return events

    def release(self, worker: str, reason: str = "released") -> list[Event]:
        """End any takeover of ``worker`` (risk cleared, episode over, worker gone)."""
        self._pending.pop(worker, None)
        events: list[Event] = []
        if worker in self._leases:
            events.append(self._end_lease(worker, reason))
        return events + self._assign()

    # -- inputs from stations -------------------------------------------------------
    def station_seen(self, station: str, *, operator: str = "", ready: bool = True, rank: int = 0) -> list[Event]:
        """A StationStatus (or liveliness PUT) from ``station``."""
        now = self._clock()
        st = self._stations.get(station)
        if st is None:
            self._stations[station] = _Station(operator, ready, rank, now, now)
        else:
            st.operator, st.ready, st.rank, st.last_seen, st.suspect = operator or st.operator, ready, rank, now, False
        return self._assign()

    def station_gone(self, station: str) -> list[Event]:
        """Liveliness DELETE of ``station``: revoke its lease, forget it, reassign."""
        st = self._stations.pop(station, None)
        events: list[Event] = []
        if st is not None and st.worker is not None:
            events.append(self._end_lease(st.worker, "liveliness", requeue=True))
        return events + self._assign()

    def on_input(self, station: str, worker: str, epoch: int, action: Sequence[float],
                 active: bool = True) -> Reject | None:
        """Apply an OperatorInput; None when accepted, else why it was dropped."""
        bad = self._check_holder(station, worker, epoch)
        if bad is not None:
            return bad
        if check_action(action) is not None:
            return check_action(action)[0]  # type: ignore[index]
        now = self._clock()
        lease = self._leases[worker]
        lease.last_input = now
        lease.action = (float(action[0]), float(action[1]))
        lease.inactive_since = None if active else (lease.inactive_since if lease.inactive_since is not None else now)
        self._stations[station].last_seen = now
        return None

    def on_handback(self, station: str, worker: str, epoch: int) -> tuple[Reject | None, list[Event]]:
        """Station hands ``worker`` back to the RL agent."""
        bad = self._check_holder(station, worker, epoch)
        if bad is not None:
            return bad, []
        return None, [self._end_lease(worker, "handback")] + self._assign()

    def on_preempt(self, station: str, worker: str) -> tuple[Reject | None, list[Event]]:
        """PreemptRequest: a free, ready station of higher rank takes ``worker``."""
        st = self._stations.get(station)
        if st is None:
            return Reject.UNKNOWN_SENDER, []
        lease = self._leases.get(worker)
        if (not self.config.allow_preemption or lease is None or st.worker is not None or not st.ready
                or lease.station == station or st.rank <= self._stations[lease.station].rank):
            return Reject.PREEMPT_REFUSED, []
        old = self._end_lease(worker, "preempted")
        grant = self._grant(worker, station, lease.request_id, lease.du, preempted_from=old.station)
        self.stats.preemptions += 1
        return None, [Preempted(worker, old.station, station, old.epoch, grant.epoch), grant] + self._assign()

    # -- time ---------------------------------------------------------------------------
    def tick(self) -> list[Event]:
        """Apply the timing rules at the clock's current time; call every few ms."""
        now, cfg = self._clock(), self.config
        events: list[Event] = []
        for worker, lease in list(self._leases.items()):
            if now - lease.last_input > cfg.lease_timeout_s:
                events.append(self._end_lease(worker, "silence", requeue=True, suspect=True))
            elif lease.inactive_since is not None and now - lease.inactive_since > cfg.deadman_grace_s:
                events.append(self._end_lease(worker, "deadman", requeue=True, suspect=True))
        for worker, p in self._pending.items():
            if not p.fallback and now - p.since >= cfg.max_wait_s:
                p.fallback = True
                self.stats.fallback_engagements += 1
                events.append(FallbackEngaged(worker, p.request_id, now - p.since))
        return events + self._assign()

    # -- queries ------------------------------------------------------------------------
    def control(self, worker: str) -> Control:
        """Who drives ``worker`` now (no counting)."""
        lease = self._leases.get(worker)
        if lease is not None:
            if lease.action is None:
                return Control(Source.WAITING, None, lease.station, lease.epoch)
            if lease.inactive_since is not None:
                return Control(Source.FALLBACK, self._fallback, lease.station, lease.epoch)
            return Control(Source.HUMAN, lease.action, lease.station, lease.epoch)
        p = self._pending.get(worker)
        if p is not None:
            return Control(Source.FALLBACK, self._fallback) if p.fallback else Control(Source.WAITING)
        return Control(Source.RL)

    def decide(self, worker: str) -> Control:
        """:meth:`control`, counted in stats; call once per step the worker takes or waits."""
        c = self.control(worker)
        if c.source is Source.HUMAN:
            self.stats.human_steps += 1
        elif c.source is Source.FALLBACK:
            self.stats.fallback_steps += 1
        elif c.source is Source.WAITING:
            self.stats.wait_steps += 1
        return c

    def holder(self, worker: str) -> tuple[str, int] | None:
        """(station, epoch) holding ``worker``, or None."""
        lease = self._leases.get(worker)
        return (lease.station, lease.epoch) if lease else None

    def pending(self) -> list[str]:
        """Pending workers in service order (highest DU first)."""
        return [w for w, _ in sorted(self._pending.items(), key=lambda kv: (-kv[1].du, kv[1].request_id))]

    def fallback_workers(self) -> list[str]:
        return [w for w, p in self._pending.items() if p.fallback]

    def stations(self) -> dict[str, tuple[str, bool, str, int]]:
        """station -> (operator, ready, worker or "", epoch or 0), for the Roster."""
        out = {}
        for sid, st in self._stations.items():
            lease = self._leases.get(st.worker) if st.worker else None
            out[sid] = (st.operator, st.ready, st.worker or "", lease.epoch if lease else 0)
        return out

    def is_known(self, station: str) -> bool:
        return station in self._stations

    # -- internals ----------------------------------------------------------------------
    def _check_holder(self, station: str, worker: str, epoch: int) -> Reject | None:
        if station not in self._stations:
            return Reject.UNKNOWN_SENDER
        lease = self._leases.get(worker)
        if lease is not None and lease.station == station and lease.epoch == epoch:
            return None
        if self._past.get((worker, epoch)) == station:
            return Reject.STALE_EPOCH
        return Reject.NOT_HOLDER

    def _free_stations(self, now: float) -> list[str]:
        free = [sid for sid, st in self._stations.items()
                if st.worker is None and st.ready and not st.suspect
                and now - st.last_seen <= self.config.station_timeout_s]
        return sorted(free, key=lambda sid: (self._stations[sid].idle_since, sid))

    def _assign(self) -> list[Event]:
        events: list[Event] = []
        free = self._free_stations(self._clock())
        for worker, station in zip(self.pending(), free):
            p = self._pending.pop(worker)
            events.append(self._grant(worker, station, p.request_id, p.du))
        return events

    def _grant(self, worker: str, station: str, request_id: int, du: float, preempted_from: str = "") -> Granted:
        now = self._clock()
        epoch = self._epochs.get(worker, 0) + 1
        self._epochs[worker] = epoch
        self._leases[worker] = _Lease(station, epoch, request_id, du, now, now)
        self._stations[station].worker = worker
        self._past[(worker, epoch)] = station
        while len(self._past) > 4096:
            self._past.popitem(last=False)
        self.stats.grants += 1
        return Granted(station, worker, epoch, request_id, du, preempted_from)

    def _end_lease(self, worker: str, reason: str, *, requeue: bool = False, suspect: bool = False) -> Revoked:
        now = self._clock()
        lease = self._leases.pop(worker)
        st = self._stations.get(lease.station)
        if st is not None:
            st.worker, st.idle_since, st.suspect = None, now, suspect
        if requeue:
            self._pending[worker] = _Pending(lease.request_id, lease.du, now)
        self.stats.revocations[reason] = self.stats.revocations.get(reason, 0) + 1
        return Revoked(lease.station, worker, lease.epoch, reason)
