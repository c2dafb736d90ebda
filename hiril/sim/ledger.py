"""A sim worker's ledger: every env step it took and how each episode ended (``hiril.sim --ledger PATH``).

It is the producer's side of the "nothing lost" check: ``python -m hiril.experiments.ledger``
compares it with the learner's ``transitions.log``. One JSON object per line, appended:

======================================================  ==============================================
``{"k": "open", "w": W, "pid": P, "t": T}``             a worker process started (a restarted worker
                                                        appends to the same file)
``{"k": "reset", "w": W, "e": E, "t": T}``              episode E began (the reset is done)
``{"k": "step", "w": W, "e": E, "s": S, "t": T}``       env step S of episode E was taken (its
                                                        Transition is (W, E, S)); with ``"end":
                                                        "terminated"`` or ``"truncated"`` when the env
                                                        ended the episode there
``{"k": "end", "w": W, "e": E, "steps": N, "end": H,``  the episode was left before the env ended it:
``"t": T}``                                             H = ``"reset"`` (a gate reset the worker
                                                        mid-episode: a new gate met it) or
                                                        ``"stopped"`` (the worker exited cleanly)
======================================================  ==============================================

``T`` is the wall clock (``time.time()``, s) when the record was made: a step is recorded after
the env took it and before its observation goes out, so its Transition (``t_ns`` set by the gate)
is always later on the same machine. A process killed mid-episode leaves no ``end`` record: the
next ``open`` (or the end of the file) says so. Each line is one ``write`` on an ``O_APPEND``
descriptor, so it is in the kernel once the call returns and a SIGKILL loses at most the line
being written; the reader tolerates that torn last line, and a writer opening a file that ends
in one cuts it off before appending.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

KINDS = ("open", "reset", "step", "end")
ENV_ENDS = ("terminated", "truncated")  # a step record's "end": the env ended the episode
LEFT_ENDS = ("reset", "stopped")  # an end record's "end": the worker left the episode open


class LedgerError(ValueError):
    """A ledger that cannot be read (not a torn last line: a corrupt one, or a bad record)."""


class StepLedger:
    """Appends one worker's records to ``path`` (see the module docstring)."""

    def __init__(self, path: Path | str, worker: str) -> None:
        self.path, self.worker = Path(path), worker
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _cut_torn_tail(self.path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self._w = json.dumps(worker)
        self.episode, self.steps, self.open_episode = -1, 0, False
        self._line({"k": "open", "w": worker, "pid": os.getpid()})

    def _line(self, rec: dict[str, Any]) -> None:
        rec["t"] = round(time.time(), 6)
        os.write(self._fd, (json.dumps(rec, separators=(",", ":")) + "\n").encode())

    def reset(self, episode: int) -> None:
        """Episode ``episode`` begins; an open one with steps ends as ``reset`` (left mid-way)."""
        self._leave("reset")
        self.episode, self.steps, self.open_episode = episode, 0, True
        self._line({"k": "reset", "w": self.worker, "e": episode})

    def step(self, episode: int, step: int, terminated: bool, truncated: bool) -> None:
        """Env step ``step`` of ``episode`` was taken (before its observation is published)."""
        # Hand-built: this runs on every env step.
        end = ',"end":"terminated"' if terminated else ',"end":"truncated"' if truncated else ""
        os.write(self._fd, (f'{{"k":"step","w":{self._w},"e":{int(episode)},"s":{int(step)}{end},'
                            f'"t":{time.time():.6f}}}\n').encode())
        self.steps += 1
        if terminated or truncated:
            self.open_episode = False

    def _leave(self, how: str) -> None:
        if self.open_episode and self.steps > 0:
            self._line({"k": "end", "w": self.worker, "e": self.episode, "steps": self.steps, "end": how})
        self.open_episode = False

    def close(self) -> None:
        """The worker exits cleanly: an open episode with steps ends as ``stopped``."""
        if self._fd < 0:
            return
        self._leave("stopped")
        os.close(self._fd)
        self._fd = -1


def _cut_torn_tail(path: Path) -> None:
    """Truncate a last line without its newline (a writer killed mid-write) so appends stay lines."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, "rb+") as fh:
        size = fh.seek(0, os.SEEK_END)
        back = min(size, 1 << 16)
        fh.seek(size - back)
        tail = fh.read(back)
        if tail.endswith(b"\n"):
            return
        cut = size - back + tail.rfind(b"\n") + 1 if b"\n" in tail else (0 if back == size else size)
        log.warning("%s: cutting a torn last line of %d bytes (a killed worker's) before appending", path, size - cut)
        fh.truncate(cut)


def read_ledger(path: Path | str) -> Iterator[dict[str, Any]]:
    """Every record of a ledger, in file order. A torn last line (no newline, not JSON) is skipped
    with a warning; any other unreadable line raises :class:`LedgerError` naming it."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no ledger at {p} (was the worker started with --ledger {p}?)")
    with open(p, "rb") as fh:
        data = fh.read()
    lines = data.split(b"\n")
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        last = i == len(lines) - 1  # no newline after it
        try:
            rec = json.loads(raw)
        except ValueError:
            if last:
                log.warning("%s: torn last line ignored (%d bytes)", p, len(raw))
                return
            raise LedgerError(f"{p} line {i + 1}: not JSON: {raw[:80]!r}") from None
        if not isinstance(rec, dict) or rec.get("k") not in KINDS or not isinstance(rec.get("w"), str):
            raise LedgerError(f"{p} line {i + 1}: not a ledger record: {raw[:80]!r}")
        if last:  # JSON but no newline: written in full only if the write was not cut; keep it
            log.warning("%s: last line has no newline (kept: it parses)", p)
        yield rec
