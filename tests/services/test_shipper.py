"""hiril.gate.shipper.TransitionShipper on a fake clock: hold while no learner, drain in
order at a bounded rate, drop the oldest beyond hold_mb, re-send the last resend_s when a
learner comes back. (The stack tests exercise the same paths through real processes.)"""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from wire_builders import rl_transition

from hiril.gate.shipper import HELD_PER_10MS, TransitionShipper, approx_size
from hiril.transport.messages import Transition
from hiril.transport.translog import read_records


@dataclass
class Msg:
    n: int
    obs: bytes = b"x" * 744  # approx_size = 1,000 bytes


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def make(hold_mb: float = 1.0, grace: float = 0.5, resend: float = 2.0):
    sent: list[int] = []
    clock = Clock()
    sh = TransitionShipper(lambda key, m: sent.append(m.n), hold_mb, grace, resend, clock=clock)
    return sh, sent, clock


def batch(a: int, b: int) -> list[tuple[str, Msg]]:
    return [("k", Msg(i)) for i in range(a, b)]


def test_holds_until_a_learner_has_been_alive_for_the_grace_then_drains_in_order() -> None:
    sh, sent, clock = make()
    assert approx_size(Msg(0)) == 1000
    sh.deliver(batch(0, 3))
    assert sent == [] and len(sh.held) == 3
    sh.learner_alive(True)
    sh.drain()
    assert sent == []  # within the grace: its subscriptions may not be up yet
    clock.t += 0.5
    sh.deliver(batch(3, 5))  # behind what is held, never ahead of it
    assert sent == [] and len(sh.held) == 5
    sh.drain()
    assert sent == [0, 1, 2, 3, 4] and sh.held_bytes == 0 and sh.counts["held_sent"] == 5
    sh.deliver(batch(5, 6))  # nothing held, learner ready: at once
    assert sent[-1] == 5


def test_a_learner_that_finished_the_run_and_left_is_no_warning_but_the_steps_in_flight_are_still_held(
        caplog: pytest.LogCaptureFixture) -> None:
    """At the end of a --episodes run the learner leaves while steps are still in flight: the gate
    holds them as ever (a learner restarted with more episodes gets them) and says why at info level;
    a learner that left before the run was done is a warning."""
    sh, sent, clock = make()
    sh.learner_alive(True)
    clock.t += 1.0
    sh.run_done = True
    sh.learner_alive(False)
    with caplog.at_level("INFO", logger="hiril.gate"):
        sh.deliver(batch(0, 2))
    assert sent == [] and len(sh.held) == 2
    assert [r.levelname for r in caplog.records] == ["INFO"] and "finished the run" in caplog.records[0].message
    caplog.clear()
    sh2, _, _ = make()
    with caplog.at_level("INFO", logger="hiril.gate"):
        sh2.deliver(batch(0, 1))
    assert [r.levelname for r in caplog.records] == ["WARNING"] and "no learner alive" in caplog.records[0].message


def test_drain_sends_at_most_the_rate_per_10_ms() -> None:
    sh, sent, clock = make(hold_mb=10.0)
    sh.deliver(batch(0, 2 * HELD_PER_10MS + 7))
    sh.learner_alive(True)
    clock.t += 1.0
    sh.drain()
    sh.drain()  # same instant: nothing more
    assert sent == list(range(HELD_PER_10MS))
    clock.t += 0.01
    sh.drain()
    clock.t += 0.01
    sh.drain()
    assert sent == list(range(2 * HELD_PER_10MS + 7)) and not sh.held


def test_beyond_hold_mb_the_oldest_are_dropped_and_counted() -> None:
    sh, sent, clock = make(hold_mb=0.005)  # room for 5 messages of 1,000 bytes
    sh.deliver(batch(0, 8))
    assert [m.n for _, m, _ in sh.held] == [3, 4, 5, 6, 7] and sh.counts["held_dropped"] == 3
    assert sh.held_bytes == 5000


def test_a_returning_learner_gets_the_last_resend_s_again_ahead_of_the_held() -> None:
    sh, sent, clock = make(resend=2.0)
    sh.learner_alive(True)
    clock.t += 1.0
    sh.deliver(batch(0, 2))
    clock.t += 1.5
    sh.deliver(batch(2, 4))  # 0, 1 sent 1.5 s ago, 2, 3 now
    clock.t += 1.0  # now 0, 1 are 2.5 s old, 2, 3 are 1 s old
    sh.deliver([])
    sh.learner_alive(False)
    sh.deliver(batch(4, 6))  # no learner: held
    assert sent == [0, 1, 2, 3] and len(sh.held) == 2
    sh.learner_alive(True)
    # The window is pruned when something goes out: at the last send (2, 3), 0 and 1 were 1.5 s
    # old, inside resend_s, so all four go again, ahead of the two held ones.
    assert sh.counts["resent"] == 4 and [m.n for _, m, _ in sh.held] == [0, 1, 2, 3, 4, 5]
    clock.t += 0.5
    sh.drain()
    assert sent == [0, 1, 2, 3, 0, 1, 2, 3, 4, 5]


def test_resend_window_forgets_what_is_older_than_resend_s() -> None:
    sh, sent, clock = make(resend=1.0)
    sh.learner_alive(True)
    clock.t += 1.0
    sh.deliver(batch(0, 2))
    clock.t += 1.5
    sh.deliver(batch(2, 3))  # 0, 1 are 1.5 s old now: pruned
    sh.learner_alive(False)
    sh.learner_alive(True)
    assert [m.n for _, m, _ in sh.held] == [2] and sh.counts["resent"] == 1


def test_hold_mb_zero_sends_regardless_and_remembers_nothing() -> None:
    sh, sent, clock = make(hold_mb=0.0)
    sh.deliver(batch(0, 3))
    assert sent == [0, 1, 2] and not sh.held and not sh.recent
    sh.learner_alive(True)
    assert not sh.held and sh.counts["resent"] == 0


# -- spool (hiril.gate --hold-dir) ------------------------------------------------------------

def wire(episode: int, step: int) -> Transition:
    return rl_transition(episode, step)


def spooled(path, clock=None, hold_mb: float = 1.0):
    sent: list[tuple[str, Transition]] = []
    sh = TransitionShipper(lambda key, m: sent.append((key, m)), hold_mb, 0.5, 2.0, clock=clock or Clock(),
                           spool=path, key_of=lambda m: f"transitions/{m.worker}")
    return sh, sent


def test_a_spool_hands_what_was_held_to_the_next_shipper_in_order(tmp_path) -> None:
    path = tmp_path / "hold" / "held-run.log"
    a, sent_a = spooled(path)
    a.deliver([("transitions/w0", wire(3, i)) for i in range(5)])  # no learner: held and spooled
    assert sent_a == [] and len(list(read_records(path))) == 5
    a.close()  # (a kill -9 leaves the same file: every record is flushed when written)
    clock = Clock()
    b, sent_b = spooled(path, clock)
    assert [(m.episode, m.step) for _, m, _ in b.held] == [(3, i) for i in range(5)]
    assert b.counts["spool_recovered"] == 5
    b.deliver([("transitions/w0", wire(4, 0))])  # behind the recovered ones
    b.learner_alive(True)
    clock.t += 0.5
    b.drain()
    assert [(k, m.episode, m.step) for k, m in sent_b] == [("transitions/w0", 3, i) for i in range(5)] + [
        ("transitions/w0", 4, 0)]
    assert list(read_records(path)) == []  # emptied once everything went out
    b.close()
    c, _ = spooled(path)
    assert not c.held and c.counts["spool_recovered"] == 0
    c.close()


def test_a_second_shipper_on_a_spool_in_use_is_refused(tmp_path) -> None:
    path = tmp_path / "held-run.log"
    a, _ = spooled(path)
    with pytest.raises(RuntimeError, match="another gate holds"):
        spooled(path)
    a.close()
    b, _ = spooled(path)  # the lock went with the first
    b.close()


def test_the_spool_is_compacted_to_what_memory_keeps(tmp_path) -> None:
    path = tmp_path / "held-run.log"
    one = approx_size(wire(0, 0))
    a, _ = spooled(path, hold_mb=20 * one / 1e6)  # room for 20
    for i in range(100):
        a.deliver([("transitions/w0", wire(0, i))])
    assert len(a.held) == 20 and a.counts["held_dropped"] == 80
    assert path.stat().st_size <= 2 * 20 * one + 4096 + one  # bounded, not 100 records
    a.close()
    b, _ = spooled(path, hold_mb=20 * one / 1e6)
    assert [m.step for _, m, _ in b.held] == list(range(80, 100))  # the newest 20, as memory had them
    b.close()


def test_a_spool_needs_the_key_of_its_messages(tmp_path) -> None:
    with pytest.raises(ValueError, match="key_of"):
        TransitionShipper(lambda k, m: None, 1.0, 0.5, 2.0, spool=tmp_path / "s.log")
