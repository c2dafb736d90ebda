"""Gate side of the takeover protocol: the :class:`~hiril.gate.arbitration.Arbiter` on the wire.

:class:`StationDesk` subscribes every station's input and status keys and the
stations' liveliness (or only the stations of its gate's shard, ``--stations``: the
subscriptions select them by id and the liveliness tokens are filtered by id), decodes and
validates what arrives (counting rejections),
feeds it to the arbiter, applies the timing rules (``Arbiter.tick``) and publishes
the resulting lease notices (LeaseGrant / LeaseRevoke / Preemption) and
TakeoverRequests. Call :meth:`StationDesk.poll` from the gate's loop thread every few
milliseconds; nothing runs in zenoh callbacks but queueing.
"""

from __future__ import annotations

import logging
import time

from hiril.gate.arbitration import Arbiter, Control, Event, FallbackEngaged, Granted, Preempted, Queued, Revoked
from hiril.metrics import OperatorWorkload
from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter
from hiril.transport.keys import ShardKeys
from hiril.transport.messages import (
    Handback,
    LeaseGrant,
    LeaseRevoke,
    OperatorInput,
    Preemption,
    PreemptRequest,
    Roster,
    StationEntry,
    StationMessage,
    StationStatus,
    TakeoverRequest,
)
from hiril.transport.session import Node

log = logging.getLogger(__name__)


class StationDesk:
    """Arbitrates operator stations for a gate on ``node`` (role "gate")."""

    def __init__(self, node: Node, arbiter: Arbiter, counter: RejectionCounter | None = None, tau: float = 0.0,
                 shard: ShardKeys | None = None) -> None:
        self.node, self.arbiter, self.tau = node, arbiter, tau
        self.shard = shard if shard is not None else ShardKeys(node.keys)
        """The stations this desk arbitrates (all unless its gate is given --stations)."""
        self.counter = counter if counter is not None else RejectionCounter()
        self._alive: set[str] = set()
        self._kinds: dict[str, str] = {}
        self._watch: dict[str, tuple[str, float]] = {}  # station -> (worker it shows, monotonic time of that status)
        self._reasons: dict[str, str] = {}  # worker -> the reason of its latest takeover request
        self.last_input: dict[str, OperatorInput] = {}
        """Latest accepted OperatorInput per station (its ``step`` says what it answers)."""
        self.workload = OperatorWorkload()
        """Per-station takeovers, reaction times, time in control and outcomes (hiril.metrics): the
        desk feeds it grants, ends and inputs; the gate feeds it the steps."""
        self._inputs = node.subscribe(self.shard.station_input, capacity=4096)
        self._status = node.subscribe(self.shard.station_status, capacity=1024)
        self._presence = node.watch_alive("station")  # every station's token: filtered by the shard in poll()
        self._input_dec = Decoder(StationMessage, counter=self.counter, is_known_sender=self._alive.__contains__)
        self._status_dec = Decoder(StationStatus, counter=self.counter, is_known_sender=self._alive.__contains__)

    # -- the gate's decisions ----------------------------------------------------------
    def request(self, worker: str, du: float, reason: str = "risk") -> list[Event]:
        """Ask for a human on ``worker`` (Delta of Eq. (23); ``reason`` from
        hiril.gate.decision.takeover_reason); broadcasts a TakeoverRequest when new. The reason goes
        on the worker's LeaseGrant too, whenever a station gets it."""
        events = self.arbiter.request(worker, du)
        for e in events:
            if isinstance(e, (Queued, Granted)) and e.worker == worker:
                self._reasons[worker] = reason
                self.node.publish(self.node.keys.takeover_request, TakeoverRequest(
                    sender=self.node.ident, worker=worker, request_id=e.request_id, du=float(du),
                    tau=float(self.tau), reason=reason, t_ns=time.time_ns()))
                break
        self._publish(events)
        return events

    def release(self, worker: str, reason: str = "released") -> list[Event]:
        events = self.arbiter.release(worker, reason)
        self._publish(events)
        return events

    def control(self, worker: str) -> Control:
        return self.arbiter.control(worker)

    def kind(self, station: str) -> str:
        """The ``kind`` from the station's last StationStatus ("human" until one arrived)."""
        return self._kinds.get(station, "human")

    def watched(self, fresh_s: float = 2.0) -> set[str]:
        """Workers a live station showed in a StationStatus of the last ``fresh_s`` s (``watch``)."""
        now = time.monotonic()
        return {w for sid, (w, t) in self._watch.items() if w and sid in self._alive and now - t <= fresh_s}

    def is_alive(self, station: str) -> bool:
        """Whether ``station``'s liveliness token is present."""
        return station in self._alive

    def decide(self, worker: str) -> Control:
        return self.arbiter.decide(worker)

    # -- the loop --------------------------------------------------------------------
    def poll(self) -> list[Event]:
        """Take in everything queued, apply the timing rules, publish notices; returns the events."""
        events: list[Event] = []
        for item in self._presence.drain():
            try:
                role, sid = self.node.keys.parse_alive(item.key)
            except ValueError:
                continue
            if not self.shard.has_station(sid):
                continue  # another gate's station
            if item.kind == "put":
                self._alive.add(sid)
            else:
                self._alive.discard(sid)
                self._watch.pop(sid, None)
                events += self.arbiter.station_gone(sid)
        for item in self._status.drain():
            msg = self._status_dec.decode(item.payload, key=item.key, expected_sender=self.node.keys.chunk(item.key, 1))
            if not isinstance(msg, Rejected):
                self._kinds[msg.sender] = msg.kind
                self._watch[msg.sender] = (msg.watch, time.monotonic())
                events += self.arbiter.station_seen(msg.sender, operator=msg.operator, ready=msg.ready, rank=msg.rank)
        for item in self._inputs.drain():
            msg = self._input_dec.decode(item.payload, key=item.key, expected_sender=self.node.keys.chunk(item.key, 1))
            if isinstance(msg, Rejected):
                continue
            reason: Reject | None
            if isinstance(msg, OperatorInput):
                reason = self.arbiter.on_input(msg.sender, msg.worker, msg.epoch, msg.action, msg.active)
                if reason is None:
                    self.last_input[msg.sender] = msg
                    self.workload.input(msg.sender, msg.worker, time.monotonic(), msg.active)
            elif isinstance(msg, Handback):
                reason, more = self.arbiter.on_handback(msg.sender, msg.worker, msg.epoch)
                events += more
            else:
                assert isinstance(msg, PreemptRequest)
                reason, more = self.arbiter.on_preempt(msg.sender, msg.worker)
                events += more
            if reason is not None:
                self.counter.add(Rejected(reason, f"{type(msg).__name__} for worker {msg.worker!r}", item.key,
                                          msg.sender))
        events += self.arbiter.tick()
        self._publish(events)
        return events

    def roster(self, workers: list[str]) -> Roster:
        """The Roster message for the current state (publish it with :meth:`publish_roster`)."""
        stations = [
            StationEntry(station=sid, operator=op, kind=self._kinds.get(sid, "human"), ready=ready, worker=w, epoch=ep)
            for sid, (op, ready, w, ep) in sorted(self.arbiter.stations().items())
        ]
        return Roster(sender=self.node.ident, stations=stations, workers=sorted(workers),
                      pending=self.arbiter.pending(), fallback=self.arbiter.fallback_workers(), tau=float(self.tau),
                      t_ns=time.time_ns())

    def publish_roster(self, workers: list[str]) -> None:
        self.node.publish(self.node.keys.roster, self.roster(workers), block=False)

    def metrics(self) -> dict[str, float]:
        """``transport/rejected/*`` and ``human/*`` counters, ``human/station/<id>/*`` workload."""
        return {**self.counter.as_metrics(), **self.arbiter.stats.as_metrics(),
                **self.workload.as_metrics(time.monotonic())}

    def _publish(self, events: list[Event]) -> None:
        keys, me, cfg, now = self.node.keys, self.node.ident, self.arbiter.config, time.time_ns()
        t = time.monotonic()
        for e in events:
            if isinstance(e, Granted):
                self.workload.granted(e.station, e.worker, t)
                self.node.publish(keys.lease(e.station), LeaseGrant(
                    sender=me, station=e.station, worker=e.worker, epoch=e.epoch, request_id=e.request_id,
                    du=e.du, lease_timeout_ms=cfg.lease_timeout_s * 1e3, min_input_hz=cfg.min_input_hz,
                    preempted_from=e.preempted_from, reason=self._reasons.get(e.worker, ""), t_ns=now))
            elif isinstance(e, Revoked):
                self.workload.ended(e.station, e.worker, t)
                if e.reason != "preempted" and e.station in self._alive:
                    self.node.publish(keys.lease(e.station), LeaseRevoke(
                        sender=me, station=e.station, worker=e.worker, epoch=e.epoch, reason=e.reason,  # type: ignore[arg-type]
                        t_ns=now))
                log.info("lease %s/%s epoch %d revoked: %s", e.station, e.worker, e.epoch, e.reason)
            elif isinstance(e, Preempted):
                self.workload.ended(e.from_station, e.worker, t)
                note = Preemption(sender=me, worker=e.worker, from_station=e.from_station, to_station=e.to_station,
                                  old_epoch=e.old_epoch, new_epoch=e.new_epoch, t_ns=now)
                for sid in (e.from_station, e.to_station):
                    self.node.publish(keys.lease(sid), note)
            elif isinstance(e, FallbackEngaged):
                log.warning("no station free for %s after %.2f s: safe fallback drives", e.worker, e.waited_s)
