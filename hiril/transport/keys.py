"""Every Zenoh key expression of the distributed stack, in one place.

All keys live under ``hiril/<run>/v1/...``. ``v1`` is the schema *major* version
(:data:`SCHEMA_MAJOR`): a build with an incompatible wire format uses another
prefix, so incompatible processes never exchange a single message. Message
*minor* versions travel inside each message (``schema`` field, see
:mod:`hiril.transport.messages`).

Who publishes what (one writer per key, so an ACL can pin it down)::

    hiril/<run>/v1/sim/<worker>/obs          sim worker -> gate       StepObs
    hiril/<run>/v1/sim/<worker>/cmd          gate -> sim worker       ActionCmd
    hiril/<run>/v1/sim/<worker>/scene        sim worker (queryable)   full Scene dict (msgpack) with road
    hiril/<run>/v1/sim/<worker>/steps        sim worker -> gate       Transition (--inference local)
    hiril/<run>/v1/tau                       gate -> sim workers      TauState (--inference local)
    hiril/<run>/v1/takeover/request          gate -> all stations     TakeoverRequest
    hiril/<run>/v1/station/<station>/lease   gate -> one station      LeaseGrant | LeaseRevoke | Preemption
    hiril/<run>/v1/station/<station>/input   station -> gate          OperatorInput | Handback | PreemptRequest
    hiril/<run>/v1/station/<station>/status  station -> gate          StationStatus
    hiril/<run>/v1/transitions/<worker>      gate -> learner          Transition | EpisodeAbort
    hiril/<run>/v1/weights/meta              learner -> gates         WeightsMeta
    hiril/<run>/v1/weights/blob              learner (queryable)      raw weights bytes (get)
    hiril/<run>/v1/metrics/<role>/<id>       any process              Metrics
    hiril/<run>/v1/roster                    gate -> consoles         Roster
    hiril/<run>/v1/intention/<worker>        gate -> consoles         Intention
    hiril/<run>/v1/alive/<role>/<id>         liveliness tokens        (no payload)

Every key of one worker or station carries its id as one chunk, so a gate can serve a shard of
them (``hiril.gate --workers 'siteA-*' --stations 'siteA-*'``): :func:`shard_chunk` turns the
pattern into Zenoh's sub-chunk wildcard (``sim/siteA-$*/obs``) and :class:`ShardKeys` subscribes it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

SCHEMA_MAJOR = 1
"""Wire-format major version; appears in every key as ``v<SCHEMA_MAJOR>``."""

Role = Literal["router", "sim", "gate", "learner", "station"]
ROLES: tuple[str, ...] = ("router", "sim", "gate", "learner", "station")
"""Process roles. Every operator station (web console or simulated operator) has role "station"."""

_ID_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")


def check_id(value: str, what: str = "id") -> str:
    """Return ``value`` if it is a valid key chunk (run, worker, station, role id).

    Allowed: 1-64 characters from ``A-Z a-z 0-9 _ . -``. Zenoh wildcards (``*``,
    ``$``), separators (``/``), ``?``/``#`` and whitespace are refused because they
    would change which keys a subscription matches.
    """
    if not isinstance(value, str):
        raise TypeError(f"{what} must be a str, got {type(value).__name__}")
    if not _ID_RE.match(value):
        raise ValueError(
            f"{what} {value!r} is not a valid key chunk: use 1-64 characters from "
            "A-Z a-z 0-9 _ . - (no '/', '*', '$', '?', '#' or spaces)"
        )
    return value


SHARD_ALL = "*"
"""The shard pattern that matches every id (one gate for the whole run)."""


def check_shard(pattern: str, what: str = "shard") -> str:
    """Return ``pattern`` if it names a shard of ids: ``*`` (every id), ``PREFIX*`` (the ids that
    start with PREFIX, e.g. ``siteA-*``) or one id (e.g. ``siteA-sim-0``).

    PREFIX and the id take the characters of :func:`check_id`; any other ``*``, ``$`` or ``/``
    is refused (Zenoh would read it as another wildcard)."""
    if not isinstance(pattern, str):
        raise TypeError(f"{what} must be a str, got {type(pattern).__name__}")
    if pattern == SHARD_ALL:
        return pattern
    body = pattern[:-1] if pattern.endswith("*") else pattern
    if not _ID_RE.match(body):
        raise ValueError(
            f"{what} {pattern!r} is not a shard: use '*' (all), a prefix followed by one '*' (e.g. 'siteA-*') "
            "or one id, with characters from A-Z a-z 0-9 _ . - (no '/', '$', '?', '#', spaces or other '*')"
        )
    return pattern


def shard_chunk(pattern: str) -> str:
    """The key chunk that selects ``pattern``'s ids: ``*`` for all, ``PREFIX$*`` for a prefix
    (Zenoh's sub-chunk wildcard: ``sim/siteA-$*/obs`` matches ``sim/siteA-sim-0/obs`` only), the id itself."""
    check_shard(pattern)
    if pattern == SHARD_ALL:
        return "*"
    return f"{pattern[:-1]}$*" if pattern.endswith("*") else pattern


def in_shard(pattern: str, ident: str) -> bool:
    """Whether ``ident`` belongs to the shard ``pattern`` (what :func:`shard_chunk` selects)."""
    if pattern == SHARD_ALL:
        return True
    return ident.startswith(pattern[:-1]) if pattern.endswith("*") else ident == pattern


@dataclass(frozen=True)
class Keys:
    """Key expressions for one training run."""

    run: str
    """Run name, the second key chunk; every process of one run uses the same value."""

    def __post_init__(self) -> None:
        check_id(self.run, "run name")

    @property
    def root(self) -> str:
        """``hiril/<run>/v1``: the prefix of every key of this run."""
        return f"hiril/{self.run}/v{SCHEMA_MAJOR}"

    @property
    def all(self) -> str:
        """Every key of this run (for recorders and debugging)."""
        return f"{self.root}/**"

    # -- simulator workers -------------------------------------------------
    def _sim(self, chunk: str, leaf: str) -> str:
        """``sim/<chunk>/<leaf>``, chunk a worker id, ``*`` or a shard's (:class:`ShardKeys`)."""
        return f"{self.root}/sim/{chunk}/{leaf}"

    def obs(self, worker: str) -> str:
        """StepObs published by sim worker ``worker`` after each reset/step."""
        return self._sim(check_id(worker, "worker id"), "obs")

    @property
    def obs_all(self) -> str:
        """Subscription matching every worker's StepObs."""
        return self._sim("*", "obs")

    def cmd(self, worker: str) -> str:
        """ActionCmd from the gate to sim worker ``worker``."""
        return f"{self.root}/sim/{check_id(worker, 'worker id')}/cmd"

    def steps(self, worker: str) -> str:
        """Transitions of sim worker ``worker`` that inferred locally, to the gate (which ships them)."""
        return self._sim(check_id(worker, "worker id"), "steps")

    @property
    def steps_all(self) -> str:
        """Subscription matching every worker's locally inferred Transitions."""
        return self._sim("*", "steps")

    @property
    def tau(self) -> str:
        """TauState (threshold, hold, what was counted) from the gate to workers that infer locally."""
        return f"{self.root}/tau"

    def scene(self, worker: str) -> str:
        """Queryable of sim worker ``worker``: a get returns its latest full scene (with road)."""
        return f"{self.root}/sim/{check_id(worker, 'worker id')}/scene"

    # -- takeovers and stations ------------------------------------------------
    @property
    def takeover_request(self) -> str:
        """TakeoverRequest broadcast by the gate to every station."""
        return f"{self.root}/takeover/request"

    def lease(self, station: str) -> str:
        """Lease notices (grant / revoke / preemption) from the gate to ``station``."""
        return f"{self.root}/station/{check_id(station, 'station id')}/lease"

    def _station(self, chunk: str, leaf: str) -> str:
        """``station/<chunk>/<leaf>``, chunk a station id, ``*`` or a shard's (:class:`ShardKeys`)."""
        return f"{self.root}/station/{chunk}/{leaf}"

    def station_input(self, station: str) -> str:
        """OperatorInput / Handback / PreemptRequest from ``station`` to the gate."""
        return self._station(check_id(station, "station id"), "input")

    @property
    def station_input_all(self) -> str:
        """Subscription matching every station's input key."""
        return self._station("*", "input")

    def station_status(self, station: str) -> str:
        """StationStatus heartbeat from ``station`` (availability, operator name)."""
        return self._station(check_id(station, "station id"), "status")

    @property
    def station_status_all(self) -> str:
        """Subscription matching every station's status key."""
        return self._station("*", "status")

    # -- learner -------------------------------------------------------------
    def transitions(self, worker: str) -> str:
        """Labelled Transitions of ``worker`` from the gate to the learner."""
        return f"{self.root}/transitions/{check_id(worker, 'worker id')}"

    @property
    def transitions_all(self) -> str:
        """Subscription matching every worker's transitions."""
        return f"{self.root}/transitions/*"

    @property
    def weights_meta(self) -> str:
        """WeightsMeta (version, sha256) published by the learner on each new version."""
        return f"{self.root}/weights/meta"

    @property
    def weights_blob(self) -> str:
        """Queryable served by the learner; a get returns the latest weights blob."""
        return f"{self.root}/weights/blob"

    @property
    def learner_progress(self) -> str:
        """LearnerProgress (updates behind, rate limit, done) published by the learner."""
        return f"{self.root}/learner/progress"

    # -- observability ---------------------------------------------------------
    def metrics(self, role: str, ident: str) -> str:
        """Metrics published by process ``ident`` of ``role``."""
        return f"{self.root}/metrics/{_role(role)}/{check_id(ident, 'process id')}"

    @property
    def metrics_all(self) -> str:
        """Subscription matching every process's metrics."""
        return f"{self.root}/metrics/**"

    @property
    def roster(self) -> str:
        """Roster (stations, leases, workers) published by the gate."""
        return f"{self.root}/roster"

    def intention(self, worker: str) -> str:
        """Intention (the policy's path ahead) of ``worker``, published by the gate."""
        return f"{self.root}/intention/{check_id(worker, 'worker id')}"

    @property
    def intention_all(self) -> str:
        """Subscription matching every worker's Intention."""
        return f"{self.root}/intention/*"

    # -- presence --------------------------------------------------------------
    def alive(self, role: str, ident: str) -> str:
        """Liveliness token of process ``ident`` with ``role``."""
        return f"{self.root}/alive/{_role(role)}/{check_id(ident, 'process id')}"

    def alive_all(self, role: str | None = None) -> str:
        """Liveliness subscription for one role, or for every role when None."""
        if role is None:
            return f"{self.root}/alive/**"
        return f"{self.root}/alive/{_role(role)}/*"

    def parse_alive(self, key: str) -> tuple[str, str]:
        """(role, id) of a liveliness key of this run; ValueError for any other key."""
        prefix = f"{self.root}/alive/"
        parts = key[len(prefix):].split("/") if key.startswith(prefix) else []
        if len(parts) != 2 or parts[0] not in ROLES:
            raise ValueError(f"{key!r} is not a liveliness key of run {self.run!r} ({prefix}<role>/<id>)")
        return parts[0], parts[1]

    def chunk(self, key: str, index: int) -> str:
        """Chunk ``index`` after the ``hiril/<run>/v1/`` prefix (e.g. 1 = worker in sim/<w>/obs)."""
        prefix = f"{self.root}/"
        if not key.startswith(prefix):
            raise ValueError(f"{key!r} is not a key of run {self.run!r} (expected prefix {prefix})")
        parts = key[len(prefix):].split("/")
        if not 0 <= index < len(parts):
            raise ValueError(f"{key!r} has no chunk {index} after {prefix}")
        return parts[index]


@dataclass(frozen=True)
class ShardKeys:
    """The subscriptions of a gate that serves a shard of the run's workers and stations
    (``--workers`` / ``--stations`` patterns of :func:`check_shard`; ``*`` = all, which is
    what the matching ``*_all`` key of :class:`Keys` subscribes)."""

    keys: Keys
    workers: str = SHARD_ALL
    """Pattern of the worker ids served."""
    stations: str = SHARD_ALL
    """Pattern of the station ids arbitrated."""

    def __post_init__(self) -> None:
        check_shard(self.workers, "worker shard")
        check_shard(self.stations, "station shard")

    @property
    def obs(self) -> str:
        """The StepObs of the shard's workers."""
        return self.keys._sim(shard_chunk(self.workers), "obs")

    @property
    def steps(self) -> str:
        """The locally inferred Transitions of the shard's workers."""
        return self.keys._sim(shard_chunk(self.workers), "steps")

    @property
    def station_input(self) -> str:
        """The input keys of the shard's stations."""
        return self.keys._station(shard_chunk(self.stations), "input")

    @property
    def station_status(self) -> str:
        """The status keys of the shard's stations."""
        return self.keys._station(shard_chunk(self.stations), "status")

    def has_worker(self, worker: str) -> bool:
        """Whether ``worker`` is one of the shard's (liveliness tokens are filtered with it)."""
        return in_shard(self.workers, worker)

    def has_station(self, station: str) -> bool:
        """Whether ``station`` is one of the shard's."""
        return in_shard(self.stations, station)


def _role(role: str) -> str:
    if role not in ROLES:
        raise ValueError(f"role {role!r} is unknown; use one of {', '.join(ROLES)}")
    return role
