"""The durable transition log: round trip, torn tails, bad files."""

from __future__ import annotations

from pathlib import Path

import pytest

from hiril.transport.translog import MAGIC, TransitionLog, read_records


def test_records_round_trip_in_order_with_offsets(tmp_path: Path) -> None:
    log = TransitionLog(tmp_path / "t.log")
    payloads = [bytes([i]) * (i + 1) for i in range(10)]
    offsets = [log.append(p) for p in payloads]
    log.close()
    got = list(read_records(tmp_path / "t.log"))
    assert [p for _, p in got] == payloads
    assert [o for o, _ in got] == offsets
    # Reading from an offset returns only what came after it.
    assert [p for _, p in read_records(tmp_path / "t.log", offsets[4])] == payloads[5:]


def test_torn_tail_is_ignored_then_truncated_by_the_next_writer(tmp_path: Path) -> None:
    path = tmp_path / "t.log"
    log = TransitionLog(path)
    log.append(b"first")
    end = log.append(b"second")
    log.close()
    with open(path, "ab") as fh:  # a crash in the middle of a record
        fh.write(b"\x40\x00\x00\x00\x01\x02")
    assert [p for _, p in read_records(path)] == [b"first", b"second"]
    log = TransitionLog(path)
    assert path.stat().st_size == end and log.offset == end
    log.append(b"third")
    log.close()
    assert [p for _, p in read_records(path)] == [b"first", b"second", b"third"]


def test_corrupt_payload_stops_reading(tmp_path: Path) -> None:
    path = tmp_path / "t.log"
    log = TransitionLog(path)
    log.append(b"good")
    log.append(b"will be damaged")
    log.close()
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    path.write_bytes(bytes(data))
    assert [p for _, p in read_records(path)] == [b"good"]


def test_bad_files_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no transition log"):
        list(read_records(tmp_path / "missing.log"))
    (tmp_path / "other.bin").write_bytes(b"NOTALOG!" + MAGIC)
    with pytest.raises(ValueError, match="bad magic"):
        list(read_records(tmp_path / "other.bin"))
    with pytest.raises(ValueError, match="fsync_every"):
        TransitionLog(tmp_path / "x.log", fsync_every=0)
