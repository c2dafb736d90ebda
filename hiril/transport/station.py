"""Station side of the takeover protocol (docs/protocol.md §6), for consoles and simulated operators.

:class:`StationClient` announces the station (liveliness token + StationStatus),
follows its lease notices and, while it holds a lease, sends OperatorInput at
``input_hz`` with the latest action given to :meth:`StationClient.set_input`. A
LeaseGrant is answered with an input at once (no waiting for the next period), so
the gate's takeover decision reaches the simulator within one round trip.

All network work happens on the client's own thread; the subscriber callback only
queues. The caller drives the policy: read :meth:`events` / :attr:`lease`, call
:meth:`set_input`, :meth:`handback`, :meth:`request_preemption`.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

from hiril.transport.codec import Decoder, Rejected, RejectionCounter, check_action
from hiril.transport.messages import (
    Handback,
    LeaseGrant,
    LeaseNotice,
    LeaseRevoke,
    OperatorInput,
    Preemption,
    PreemptRequest,
    StationStatus,
)
from hiril.transport.session import Node

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Lease:
    worker: str
    epoch: int


class StationClient:
    """One operator station on an open :class:`Node` (role "station")."""

    def __init__(self, node: Node, *, operator: str, kind: str = "human", rank: int = 0,
                 input_hz: float = 50.0, status_hz: float = 4.0) -> None:
        if node.role != "station":
            raise ValueError(f"StationClient needs a Node with role 'station', got {node.role!r}")
        if input_hz < 20.0:
            raise ValueError(f"input_hz={input_hz}: the protocol needs >= 20 Hz while holding a lease")
        if status_hz < 2.0:
            raise ValueError(f"status_hz={status_hz}: send StationStatus at >= 2 Hz")
        self.node, self.id = node, node.ident
        self.operator, self.kind, self.rank = operator, kind, rank
        self._input_period, self._status_period = 1.0 / input_hz, 1.0 / status_hz
        self._lock = threading.Lock()
        self._action: tuple[float, float] = (0.0, 0.0)
        self._active = False
        self._step = -1
        self._ready = True
        self._watch = ""
        self._lease: Lease | None = None
        self._seq = 0
        self._events: queue.Queue[LeaseNotice] = queue.Queue()
        self._outbox: queue.Queue[Handback | PreemptRequest] = queue.Queue()
        self.counter = RejectionCounter()
        self._decoder = Decoder(LeaseNotice, counter=self.counter)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.inputs_sent = 0

    # -- control from the operator policy / UI -------------------------------------
    def start(self) -> StationClient:
        """Announce the station and start sending status (and inputs while leased)."""
        self.node.announce()
        self._notices = self.node.subscribe(self.node.keys.lease(self.id), capacity=256)
        self._thread = threading.Thread(target=self._run, name=f"station-{self.id}", daemon=True)
        self._thread.start()
        return self

    def set_input(self, action: Sequence[float], active: bool = True, step: int = -1) -> None:
        """Latest [steer, accel] and dead-man state; sent with every OperatorInput.

        ``step``: the StepObs step this action answers (simulated stations), -1 for none."""
        bad = check_action(action)
        if bad is not None:
            raise ValueError(f"set_input: {bad[1]}")
        with self._lock:
            self._action, self._active, self._step = (float(action[0]), float(action[1])), bool(active), int(step)

    def push(self) -> None:
        """Send the current input now (from the caller's thread) instead of at the next period.

        A simulated station calls it right after :meth:`set_input` for a new step, so the
        lockstep worker does not wait for the timer. Safe to call from one other thread."""
        self._send_input()

    def set_ready(self, ready: bool) -> None:
        with self._lock:
            self._ready = bool(ready)

    def set_watch(self, worker: str) -> None:
        """The worker this station shows now ("" = none), sent with every StationStatus: the gate
        sends a watched worker's Intention (the policy's path ahead)."""
        with self._lock:
            self._watch = str(worker)

    @property
    def lease(self) -> Lease | None:
        """(worker, epoch) held now, or None."""
        with self._lock:
            return self._lease

    def events(self, timeout: float | None = 0.0) -> list[LeaseNotice]:
        """Lease notices received since the last call (waits up to ``timeout`` s for the first)."""
        out: list[LeaseNotice] = []
        try:
            out.append(self._events.get(timeout=timeout) if timeout else self._events.get_nowait())
            while True:
                out.append(self._events.get_nowait())
        except queue.Empty:
            return out

    def handback(self) -> bool:
        """Give the held worker back; False when holding nothing."""
        with self._lock:
            lease, self._lease = self._lease, None
        if lease is None:
            return False
        self._outbox.put(Handback(sender=self.id, worker=lease.worker, epoch=lease.epoch, t_ns=time.time_ns()))
        return True

    def request_preemption(self, worker: str) -> None:
        self._outbox.put(PreemptRequest(sender=self.id, worker=worker, t_ns=time.time_ns()))

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the thread, then close the node (undeclares everything)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self.node.close()

    # -- the client's thread --------------------------------------------------------------
    def _apply(self, notice: LeaseNotice) -> None:
        with self._lock:
            if isinstance(notice, LeaseGrant) and notice.station == self.id:
                self._lease = Lease(notice.worker, notice.epoch)
            elif isinstance(notice, LeaseRevoke) and self._lease == Lease(notice.worker, notice.epoch):
                self._lease = None
            elif isinstance(notice, Preemption) and notice.from_station == self.id \
                    and self._lease == Lease(notice.worker, notice.old_epoch):
                self._lease = None
        self._events.put(notice)

    def _send_input(self) -> None:
        with self._lock:
            lease, action, active, step = self._lease, self._action, self._active, self._step
            self._seq += 1
            seq = self._seq
        if lease is not None:
            self.node.publish(self.node.keys.station_input(self.id), OperatorInput(
                sender=self.id, worker=lease.worker, epoch=lease.epoch, seq=seq,
                action=list(action), active=active, step=step, t_ns=time.time_ns()), block=False)
            self.inputs_sent += 1

    def _send_status(self) -> None:
        with self._lock:
            ready, watch = self._ready, self._watch
        self.node.publish(self.node.keys.station_status(self.id), StationStatus(
            sender=self.id, operator=self.operator, kind=self.kind, ready=ready,  # type: ignore[arg-type]
            rank=self.rank, watch=watch, t_ns=time.time_ns()), block=False)

    def _run(self) -> None:
        # First status one period after the liveliness token, so the gate knows the token first.
        next_input = time.monotonic()
        next_status = next_input + self._status_period
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_status:
                self._send_status()
                next_status = now + self._status_period
            while not self._outbox.empty():
                self.node.publish(self.node.keys.station_input(self.id), self._outbox.get_nowait(), block=False)
            if now >= next_input:
                self._send_input()
                next_input = now + self._input_period
            item = self._notices.get(timeout=max(0.0, min(next_input, next_status) - time.monotonic()))
            if item is None:
                continue
            notice = self._decoder.decode(item.payload, key=item.key)
            if isinstance(notice, Rejected):
                continue
            granted = isinstance(notice, LeaseGrant) and notice.station == self.id
            self._apply(notice)
            if granted:  # answer a grant at once: the worker waits for the first input
                self._send_input()
                next_input = time.monotonic() + self._input_period
