"""hiril.sim.local.Window: its batches (hiril.sim --batch-steps, --batch-ms) and its spool
(hiril.sim --spool-dir): every step goes out once, in order, in as few messages as the rules
allow; what the gate has not acknowledged survives the worker's process, what it has does not
come back, and the file stays small.

The kill test SIGKILLs a real process mid-run; the others drive a Window with a recording bus.
tests/services/test_episode_numbers.py kills a real local worker and its gate together and checks
the whole path with the worker's ledger."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import msgspec
import pytest
from wire_builders import rl_transition

from hiril.sim.local import SPOOL_SLACK, Window
from hiril.transport.codec import Decoder, Rejected, encode
from hiril.transport.messages import StepBatch, StepsMessage, Transition
from hiril.transport.translog import read_records


class Bus:
    """What the window published: the (episode, step) of every Transition, and the messages."""

    def __init__(self) -> None:
        self.sent: list[tuple[int, int]] = []
        self.messages: list[list[tuple[int, int]]] = []
        self.dec = Decoder(StepsMessage)

    def publish(self, key: str, data: bytes, express: bool = True) -> None:
        msg = self.dec.decode(data)
        assert not isinstance(msg, Rejected), msg
        items = msg.items if isinstance(msg, StepBatch) else [msg]
        self.messages.append([(tr.episode, tr.step) for tr in items])
        self.sent += self.messages[-1]


def tr(episode: int, step: int, worker: str = "sim-0") -> Transition:
    return rl_transition(episode, step, worker, sender=worker, fill=step)


def window(path: Path | None, worker: str = "sim-0", batch_steps: int = 1,
           batch_s: float = 0.0) -> tuple[Window, Bus]:
    bus = Bus()
    return Window(bus, "sim/sim-0/steps", 0.5, path, worker, batch_steps, batch_s), bus  # type: ignore[arg-type]


def keys(w: Window) -> list[tuple[int, int]]:
    return [(e, s) for e, s, _ in w.items]


def test_a_new_window_recovers_exactly_the_unacknowledged_transitions_in_order(tmp_path: Path) -> None:
    path = tmp_path / "sims" / "unacked-run-sim-0.log"
    a, bus = window(path)
    for s in range(10):
        a.send(tr(3, s))
    a.ack((3, 5))  # the gate took steps 0-5
    a.send(tr(3, 10))
    assert bus.sent == [(3, s) for s in range(11)]
    a.close()
    b, _ = window(path)
    assert b.recovered == 5 and keys(b) == [(3, 6), (3, 7), (3, 8), (3, 9), (3, 10)]
    assert [data for *_, data in b.items] == [encode(tr(3, s)) for s in range(6, 11)]  # the bytes sent
    b.drop_before(4)  # the gate moved the worker on to episode 4
    b.send(tr(4, 0))
    b.close()
    c, _ = window(path)
    assert keys(c) == [(4, 0)]
    c.clear()
    c.close()
    d, _ = window(path)
    assert d.recovered == 0 and not d.items


def test_a_sigkilled_worker_leaves_its_unacknowledged_steps_for_the_next_one(tmp_path: Path) -> None:
    path = tmp_path / "unacked-run-sim-0.log"
    child = textwrap.dedent(f"""
        import sys, time
        sys.path[:0] = [{str(Path(__file__).parent)!r}, {str(Path(__file__).parents[1])!r}]  # the module, its helpers
        from test_worker_spool import window, tr
        w, _ = window(__import__("pathlib").Path({str(path)!r}))
        for s in range(3 * {SPOOL_SLACK}):  # past a rewrite or two
            w.send(tr(7, s))
            if s % 20 == 19:
                w.ack((7, s - 7))  # the gate lags 7 steps behind
        print("ready", flush=True)
        time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        with pytest.raises(RuntimeError, match="another process of worker 'sim-0' holds"):
            window(path)  # one process per spool
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.kill()
        p.wait(timeout=30)
    last = 3 * SPOOL_SLACK - 1
    acked = last - last % 20 - 1 - 7  # the last mark: s - 7 at s = 19 mod 20
    w, _ = window(path)
    assert keys(w) == [(7, s) for s in range(acked + 1, last + 1)]
    assert w.recovered == last - acked


def test_the_spool_stays_near_the_window_however_long_the_run(tmp_path: Path) -> None:
    path = tmp_path / "unacked-run-sim-0.log"
    w, _ = window(path)
    sizes = []
    for s in range(20 * SPOOL_SLACK):
        w.send(tr(0, s))
        if s % 10 == 9:
            w.ack((0, s - 5))
        if s % SPOOL_SLACK == 0:
            sizes.append(path.stat().st_size)
    one = len(encode(tr(0, 0))) + 8
    assert max(sizes) < (SPOOL_SLACK + 20) * one, sizes  # bounded: rewritten, not grown
    w.close()
    records = list(read_records(path))
    assert len(records) <= SPOOL_SLACK + 10


def test_a_spool_of_another_worker_is_refused_with_what_to_do(tmp_path: Path) -> None:
    path = tmp_path / "unacked-run-sim-0.log"
    a, _ = window(path, "sim-1")
    a.send(tr(0, 0, "sim-1"))
    a.close()
    with pytest.raises(ValueError, match="holds steps of worker 'sim-1', not of 'sim-0'.*delete it"):
        window(path, "sim-0")
    assert path.stat().st_size > 8  # nothing of it was lost
    b, _ = window(path, "sim-1")  # and its lock was let go
    assert keys(b) == [(0, 0)]


def test_a_torn_last_record_is_cut_and_the_rest_recovered(tmp_path: Path) -> None:
    path = tmp_path / "unacked-run-sim-0.log"
    a, _ = window(path)
    for s in range(4):
        a.send(tr(1, s))
    a.close()
    with open(path, "ab") as fh:
        fh.write(b"\x40\x00\x00\x00garbage")  # a write cut by the kill
    b, _ = window(path)
    assert keys(b) == [(1, s) for s in range(4)]
    b.send(tr(1, 4))
    b.close()
    c, _ = window(path)
    assert keys(c) == [(1, s) for s in range(5)]


# -- batches -----------------------------------------------------------------------------------------

def test_batches_go_out_full_in_order_and_each_step_once(tmp_path: Path) -> None:
    w, bus = window(tmp_path / "s.log", batch_steps=8, batch_s=60.0)
    for s in range(20):
        w.send(tr(0, s))
    assert bus.messages == [[(0, s) for s in range(8)], [(0, s) for s in range(8, 16)]]
    assert w.pending == 4
    w.flush()  # before a takeover request
    assert bus.sent == [(0, s) for s in range(20)] and w.pending == 0 and w.messages == 3
    w.flush()
    assert w.messages == 3  # nothing pending, nothing sent


def test_a_step_waits_at_most_batch_s_and_an_episode_end_goes_at_once(tmp_path: Path) -> None:
    w, bus = window(None, batch_steps=32, batch_s=60.0)
    w.send(tr(2, 0))
    w.flush_due()
    assert bus.sent == []  # younger than batch_s
    w.pending_since -= 61.0  # its age, without a wall-clock race: it has waited past batch_s
    w.flush_due()
    assert bus.sent == [(2, 0)]
    w.send(tr(2, 1))
    w.send(tr(2, 2), flush=True)  # the terminal step: the gate resets the worker on it
    assert bus.messages[-1] == [(2, 1), (2, 2)]


def test_a_resend_carries_the_pending_steps_too_and_acks_never_drop_unsent_ones(tmp_path: Path) -> None:
    w, bus = window(None, batch_steps=4, batch_s=60.0)
    for s in range(6):
        w.send(tr(1, s))  # 0-3 out, 4-5 pending
    w.ack((1, 3))
    assert w.pending == 2 and [x[:2] for x in w.items] == [(1, 4), (1, 5)]
    w.resend_due(now=True)
    assert bus.messages[-1] == [(1, 4), (1, 5)] and w.pending == 0
    assert w.resent == 0  # they had not gone out before: not a re-send
    w.resend_due(now=True)
    assert w.resent == 2


def test_a_batch_decodes_as_the_transitions_it_carries_and_a_foreign_item_is_refused() -> None:
    from hiril.sim.local import _BatchOut

    items = [tr(0, s) for s in range(3)]
    dec = Decoder(StepsMessage)
    got = dec.decode(encode(_BatchOut(sender="sim-0", items=[msgspec.Raw(encode(t)) for t in items])))
    assert isinstance(got, StepBatch) and list(got.items) == items
    bad = dec.decode(encode(StepBatch(sender="sim-0", items=[tr(0, 0), tr(0, 1, worker="sim-9")])))
    assert isinstance(bad, Rejected) and "items[1] claims sender 'sim-9'" in bad.detail
    nan = msgspec.structs.replace(tr(0, 2), reward=float("nan"))
    bad = dec.decode(encode(StepBatch(sender="sim-0", items=[tr(0, 1), nan])))
    assert isinstance(bad, Rejected) and "items[1] (episode 0 step 2)" in bad.detail
    assert isinstance(dec.decode(encode(StepBatch(sender="sim-0", items=[]))), Rejected)
