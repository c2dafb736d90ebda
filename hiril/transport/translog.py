"""Durable, append-only transition log (ARCHITECTURE §7: human data must not be lost).

File layout: the 8-byte magic ``HIRILTL1``, then records ``<u32 length><u32 crc32><payload>``
(little-endian), one per message received on ``transitions/<worker>``. The payload is
the message exactly as it came off the wire (MessagePack, already validated), so the
log is readable with any MessagePack library and decodes with
``hiril.transport.codec.Decoder(TransitionMessage)``. The embedded trainer (hiril.train)
writes the same records, a ``Transition`` per env step, into its run directory; both are
what ``python -m hiril.experiments.export`` turns into a Minari dataset.

The learner appends a record *before* it adds the transition to replay; a restarted
learner loads its checkpoint (which stores the log offset it had reached) and re-adds
every record after that offset. A torn last record (crash mid-write) is detected by
its length / CRC and ignored, and the next append truncates it away.
"""

from __future__ import annotations

import fcntl
import logging
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)

MAGIC = b"HIRILTL1"
LOG_NAME = "transitions.log"
"""The log's file name in a run directory (hiril.learner's and hiril.train's)."""
_HEAD = struct.Struct("<II")


def read_records(path: Path | str, start: int = 0) -> Iterator[tuple[int, bytes]]:
    """(offset after the record, payload) for every intact record at or after byte ``start``.

    ``start`` 0 means the beginning (after the magic). Stops at the first torn record."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no transition log at {p}")
    with open(p, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise ValueError(f"{p} is not a HiRIL transition log (bad magic); point --run-dir at a learner run")
        pos = max(start, len(MAGIC))
        fh.seek(pos)
        while True:
            head = fh.read(_HEAD.size)
            if len(head) < _HEAD.size:
                if head:
                    log.warning("%s: torn record header at byte %d ignored", p, pos)
                return
            n, crc = _HEAD.unpack(head)
            payload = fh.read(n)
            if len(payload) < n or zlib.crc32(payload) != crc:
                log.warning("%s: torn or corrupt record at byte %d ignored (and everything after it)", p, pos)
                return
            pos += _HEAD.size + n
            yield pos, payload


def lock_beside(path: Path, refusal: str) -> IO[str]:
    """Hold an exclusive lock on ``<path>.lock`` for as long as the returned file stays open (one
    writer per log: a second process is refused with ``RuntimeError(refusal)``); closing the file,
    or the process dying, releases it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(path.with_name(path.name + ".lock"), "w")  # noqa: SIM115 - held by the caller
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise RuntimeError(refusal) from None
    return fh


def replace_records(path: Path | str, payloads: Iterable[bytes], fsync: bool = True) -> None:
    """Make ``path`` a log of exactly ``payloads``: written beside it (``<path>.tmp``), then renamed
    over it, so a process killed at any moment leaves the old file or the new one, whole. With
    ``fsync`` the new file is on disk before the rename (it survives a machine crash too)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(MAGIC)
        for payload in payloads:
            fh.write(_HEAD.pack(len(payload), zlib.crc32(payload)))
            fh.write(payload)
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())
    os.replace(tmp, p)


class TransitionLog:
    """Appends records to ``path`` (created with its magic when new)."""

    def __init__(self, path: Path | str, fsync_every: int = 256) -> None:
        if fsync_every < 1:
            raise ValueError(f"fsync_every must be >= 1, got {fsync_every}")
        self.path = Path(path)
        self.fsync_every = fsync_every
        end = len(MAGIC)
        if self.path.exists() and self.path.stat().st_size > 0:
            for end, _ in read_records(self.path):  # noqa: B007 - end (of the last record) is read after the loop
                pass
            if end != self.path.stat().st_size:
                log.warning("%s: truncating a torn tail of %d bytes", self.path, self.path.stat().st_size - end)
                os.truncate(self.path, end)
            self._fh = open(self.path, "ab")  # noqa: SIM115
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb")  # noqa: SIM115
            self._fh.write(MAGIC)
            self._fh.flush()
        self.offset = end
        self.records = 0
        self._unsynced = 0

    def append(self, payload: bytes) -> int:
        """Write one record (flushed to the OS at once); returns the offset after it.

        A write that fails (a full disk) cuts the file back to the end of the last whole record, so
        every record appended before stays readable and the file stays appendable, and raises OSError
        naming the file and that offset; nothing returned earlier is lost."""
        try:
            self._fh.write(_HEAD.pack(len(payload), zlib.crc32(payload)))
            self._fh.write(payload)
            self._fh.flush()
        except OSError as exc:
            self._rollback()
            raise OSError(exc.errno, f"{self.path}: cannot append a record at byte {self.offset} "
                          f"({exc.strerror or exc}); every record before that byte is intact. Free space and retry"
                          ) from exc
        self.offset += _HEAD.size + len(payload)
        self.records += 1
        self._unsynced += 1
        if self._unsynced >= self.fsync_every:
            self.sync()
        return self.offset

    def _rollback(self) -> None:
        """Drop what a failed append left (in the buffer and on disk) and reopen at the last whole record."""
        try:
            self._fh.close()  # its flush may fail again: the unwritten bytes go with it
        except OSError:
            pass
        os.truncate(self.path, self.offset)
        self._fh = open(self.path, "ab")  # noqa: SIM115

    def sync(self) -> None:
        """fsync: the records survive a machine crash, not just a process crash."""
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._unsynced = 0

    def close(self) -> None:
        if not self._fh.closed:
            self.sync()
            self._fh.close()
