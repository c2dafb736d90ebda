"""How the gate ships transitions to the learner: at once while a learner is alive, held in
memory while none is, re-sent when one comes back (hiril.gate, docs/distributed.md).

* ``deliver`` publishes a pass's completed transitions/aborts in order, or holds them
  (behind what is already held) while no learner has been alive for ``hold_grace_s``;
  beyond ``hold_mb`` the oldest held go first (counted in ``held_dropped``).
* ``drain`` sends what is held, oldest first, at most HELD_PER_10MS every 10 ms.
* ``learner_alive(True)`` after none was alive puts what went out in the last ``resend_s``
  (which the old learner may not have logged) ahead of the held ones: the learner drops
  what it already has.
``hold_mb`` 0 sends regardless: nothing is held or re-sent.

With a ``spool`` file (``hiril.gate --hold-dir``) what is held is also appended there
(hiril.transport.translog's record format, each message as it goes on the wire), so a gate
killed while it holds loses nothing: the next gate of the run loads the spool at start and
sends it first (the learner drops what it already has: learner/duplicates). The spool is
emptied whenever the backlog is. The re-send of the last resend_s is memory only: it repeats
what went out, which the learner has in all but the rarest case. One gate per spool: a second
one is refused (an exclusive lock on ``<spool>.lock``).
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hiril.transport.codec import Decoder, Rejected, encode
from hiril.transport.messages import TransitionMessage
from hiril.transport.translog import TransitionLog, lock_beside, read_records, replace_records

log = logging.getLogger("hiril.gate")

HELD_PER_10MS = 200  # held transitions sent per 10 ms once a learner is back (20,000/s)


def approx_size(msg: Any) -> int:
    """Bytes a held message costs, roughly: its observations plus a fixed 256 for the rest."""
    return 256 + len(getattr(msg, "obs", b"")) + len(getattr(msg, "next_obs", b""))


class TransitionShipper:
    """Delivery of (key, message) pairs to the learner through ``publish``."""

    def __init__(self, publish: Callable[[str, Any], None], hold_mb: float, hold_grace_s: float, resend_s: float,
                 clock: Callable[[], float] = time.monotonic, spool: Path | None = None,
                 key_of: Callable[[Any], str] | None = None) -> None:
        """``key_of``: the key a message recovered from the spool goes out on (needed with ``spool``)."""
        self.publish, self.clock = publish, clock
        self.hold_mb, self.hold_grace_s, self.resend_s = hold_mb, hold_grace_s, resend_s
        self.held: deque[tuple[str, Any, int]] = deque()  # (key, message, bytes) kept while no learner is alive
        self.held_bytes = 0
        self.counts = {"held_dropped": 0, "held_sent": 0, "resent": 0, "spool_recovered": 0}
        self.recent: deque[tuple[float, str, Any]] = deque()  # (sent at, key, msg) of the last resend_s
        self._next_drain = 0.0
        self._learner_since: float | None = None  # when a learner was first seen alive (None: none is)
        self.run_done = False
        """The learner said the run reached its --episodes (LearnerProgress.done): one leaving now ends
        the run, it has not crashed. What is held then is the rest of the steps in flight, kept for a
        learner restarted with a higher --episodes; the gate says so at info level, not as a warning."""
        self.spool_path = spool
        self._spool: Any = None  # hiril.transport.translog.TransitionLog while spooling
        self._lock: Any = None
        if spool is not None:
            if key_of is None:
                raise ValueError("a spool needs key_of (the key of a recovered message)")
            self._open_spool(spool, key_of)

    # -- spool ---------------------------------------------------------------------------
    def _open_spool(self, path: Path, key_of: Callable[[Any], str]) -> None:
        self._lock = lock_beside(path, f"another gate holds {path}: one gate per run and --hold-dir "
                                 "(stop it, or give this gate another --hold-dir)")  # held for the gate's life
        if path.exists() and path.stat().st_size > 0:
            dec, bad = Decoder(TransitionMessage), 0
            for _, payload in read_records(path):
                msg = dec.decode(payload)
                if isinstance(msg, Rejected):
                    bad += 1
                    continue
                self._hold_one(key_of(msg), msg)
            self.counts["spool_recovered"] = len(self.held)
            if self.held or bad:
                log.warning("recovered %d held transitions from %s (a gate before this one held them; %d "
                            "unreadable records skipped): they go to the learner first", len(self.held), path, bad)
        self._spool = TransitionLog(path)

    def _rewrite_spool(self) -> None:
        """Make the spool hold exactly what is held now (written aside, then renamed over it):
        empty once everything went out, or compacted when what was dropped beyond hold_mb
        makes it twice as large as that."""
        path = self._spool.path
        self._spool.close()
        replace_records(path, (encode(msg) for _, msg, _ in self.held))
        self._spool = TransitionLog(path)

    def close(self) -> None:
        """Sync and close the spool (what is still held stays in it for the next gate)."""
        if self._spool is not None:
            self._spool.close()
            self._spool = None
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    def _hold_one(self, key: str, msg: Any) -> None:
        n = approx_size(msg)
        self.held.append((key, msg, n))
        self.held_bytes += n
        while self.held_bytes > self.hold_mb * 1e6 and self.held:
            self.held_bytes -= self.held.popleft()[2]
            self.counts["held_dropped"] += 1

    def ready(self) -> bool:
        """A learner has been alive for hold_grace_s (its subscriptions are up by then)."""
        return self._learner_since is not None and self.clock() - self._learner_since >= self.hold_grace_s

    def learner_alive(self, alive: bool) -> None:
        """Presence changed: whether any learner is alive now."""
        if not alive:
            self._learner_since = None
        elif self._learner_since is None:
            self._learner_since = self.clock()
            self._learner_back()

    def _send(self, key: str, msg: Any) -> None:
        """Publish one transition/abort and remember it for resend_s."""
        self.publish(key, msg)
        if self.resend_s > 0 and self.hold_mb > 0:
            now = self.clock()
            self.recent.append((now, key, msg))
            while self.recent and self.recent[0][0] < now - self.resend_s:
                self.recent.popleft()

    def _learner_back(self) -> None:
        if not self.recent:
            return
        log.info("learner back: re-sending the %d transitions of the last %.1f s before the old one left",
                 len(self.recent), self.resend_s)
        again = [(key, msg, approx_size(msg)) for _, key, msg in self.recent]
        self.recent.clear()
        self.held.extendleft(reversed(again))
        self.held_bytes += sum(n for *_, n in again)
        self.counts["resent"] += len(again)

    def deliver(self, out: list[tuple[str, Any]]) -> None:
        """Publish ``out`` when a learner is ready and nothing is held; else hold it (behind what is)."""
        if self.hold_mb <= 0 or (not self.held and self.ready()):
            for key, msg in out:
                self._send(key, msg)
            return
        if out and not self.held:
            where = f", spooled to {self.spool_path}" if self._spool is not None else ", in memory only"
            if self.run_done:
                log.info("the learner finished the run (--episodes) and left: holding the steps still in flight "
                         "for a learner restarted with a higher --episodes (up to %.0f MB%s)", self.hold_mb, where)
            else:
                log.warning("no learner alive: holding transitions (up to %.0f MB%s)", self.hold_mb, where)
        if self._spool is not None and out:
            for _, msg in out:
                self._spool.append(encode(msg))
        for key, msg in out:
            self._hold_one(key, msg)
        if self._spool is not None and self._spool.offset > 2 * self.hold_mb * 1e6 + 4096:
            self._rewrite_spool()  # the oldest were dropped beyond hold_mb: the disk keeps what memory does

    def drain(self) -> None:
        """Send held transitions, oldest first, at most HELD_PER_10MS every 10 ms (a learner's
        subscriber queue holds 65,536; a burst larger than that would overflow it)."""
        now = self.clock()
        if not self.held or not self.ready() or now < self._next_drain:
            return
        self._next_drain = now + 0.01
        for _ in range(min(HELD_PER_10MS, len(self.held))):
            key, msg, n = self.held.popleft()
            self.held_bytes -= n
            self._send(key, msg)
            self.counts["held_sent"] += 1
        if not self.held:
            log.info("learner alive: every held transition sent (%d so far)", self.counts["held_sent"])
            if self._spool is not None:
                self._rewrite_spool()
