"""Durable files under faults (issue 18 part 8): a SIGKILL at a random moment of a checkpoint write or
a transition-log append never leaves a file the next start cannot read, and a full disk gives an
error naming the file and loses no record already appended.

The kill loops run the real writers (hiril.train.rundir.save_checkpoint, which hiril.train, the
learner and the periodic evaluation use, and hiril.transport.translog.TransitionLog) in a child
process and SIGKILL it after a random delay, again and again."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from hiril.train.rundir import save_checkpoint
from hiril.transport.translog import TransitionLog, read_records

KILLS = 8

CHECKPOINT_CHILD = textwrap.dedent("""
    import sys, numpy as np, torch  # torch imported before "ready": the kill meets writes, not the import
    from pathlib import Path
    from hiril.train.rundir import save_checkpoint
    path, i = Path(sys.argv[1]), int(sys.argv[2])
    print("ready", flush=True)
    while True:  # ~4 MB per checkpoint: a write takes long enough to be met by a kill
        save_checkpoint({"i": i, "data": np.full(500_000, i, dtype=np.float64)}, path)
        i += 1
""")

LOG_CHILD = textwrap.dedent("""
    import sys
    from hiril.transport.translog import TransitionLog, read_records
    path = sys.argv[1]
    n = sum(1 for _ in read_records(path)) if __import__("os").path.exists(path) else 0
    log = TransitionLog(path, fsync_every=64)  # cuts a torn tail off first
    print("ready", flush=True)
    while True:
        log.append(n.to_bytes(8, "little") * (1 + n % 300))  # records of varied length
        n += 1
""")


def _kill_at_random(code: str, args: list[str], rng: np.random.Generator) -> None:
    """Start ``code`` in a child, wait for its "ready" line, SIGKILL it 5-400 ms later."""
    proc = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(float(rng.uniform(0.005, 0.4)))
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)


def test_a_checkpoint_killed_mid_write_is_the_previous_or_the_next_never_torn(tmp_path: Path) -> None:
    path, rng, seen, mid_write = tmp_path / "last.pt", np.random.default_rng(0), [], 0
    for _ in range(KILLS):
        start = torch.load(path, weights_only=False)["i"] + 1 if path.exists() else 0
        _kill_at_random(CHECKPOINT_CHILD, [str(path), str(start)], rng)
        mid_write += path.with_name("last.pt.tmp").exists()  # the kill met a write: its torn temporary file
        if path.exists():
            state = torch.load(path, weights_only=False)  # must load: never a torn file
            assert np.all(state["data"] == state["i"]) and state["i"] >= start - 1
            seen.append(state["i"])
    assert seen and seen[-1] > 0, "no checkpoint was ever completed between kills"
    assert mid_write > 0, "no kill met a write: the test did not test what it says"


def test_a_log_killed_mid_append_keeps_every_whole_record_and_takes_more(tmp_path: Path) -> None:
    path, rng = tmp_path / "transitions.log", np.random.default_rng(1)
    counts = []
    for _ in range(KILLS):
        _kill_at_random(LOG_CHILD, [str(path)], rng)
        records = [p for _, p in read_records(path)]
        for n, payload in enumerate(records):  # every record whole and in order: 0, 1, 2, ...
            assert payload == n.to_bytes(8, "little") * (1 + n % 300), n
        counts.append(len(records))
    assert counts == sorted(counts) and counts[-1] > counts[0] > 0  # each restart went on from the last record


class _FullDisk:
    """Stands in for the log's file object once the disk is full: a write gets a few bytes out, then ENOSPC."""

    def __init__(self, fh) -> None:  # noqa: ANN001
        self.fh = fh

    def write(self, b: bytes) -> int:
        self.fh.write(b[:3])
        self.fh.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def flush(self) -> None:
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()

    @property
    def closed(self) -> bool:
        return self.fh.closed


def test_a_full_disk_names_the_log_and_loses_no_appended_record(tmp_path: Path) -> None:
    path = tmp_path / "transitions.log"
    log = TransitionLog(path)
    for n in range(5):
        log.append(bytes([n]) * 10)
    end = log.offset
    log._fh = _FullDisk(log._fh)
    with pytest.raises(OSError, match=r"transitions\.log: cannot append a record at byte") as err:
        log.append(b"x" * 10)
    assert err.value.errno == errno.ENOSPC and "intact" in str(err.value)
    assert path.stat().st_size == end  # the partial record is gone
    log.append(b"after")  # space again: the log takes records where it left off
    log.close()
    assert [p for _, p in read_records(path)] == [bytes([n]) * 10 for n in range(5)] + [b"after"]


def test_a_checkpoint_that_cannot_be_written_names_the_file_and_keeps_the_old_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "last.pt"
    save_checkpoint({"i": 1}, path)

    def full(obj, f, *a, **k):  # noqa: ANN001, ANN002, ANN003 - torch.save's signature
        Path(f).write_bytes(b"partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(OSError, match=r"cannot write the checkpoint .*last\.pt .*untouched") as err:
        save_checkpoint({"i": 2}, path)
    assert err.value.errno == errno.ENOSPC
    monkeypatch.undo()
    assert torch.load(path, weights_only=False) == {"i": 1}
    assert not (tmp_path / "last.pt.tmp").exists()
