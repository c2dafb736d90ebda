"""Takeover arbitration on a fake clock: leases, epochs, revocation, priority, fallback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hiril.gate.arbitration import (
    SAFE_FALLBACK_ACTION,
    Arbiter,
    ArbitrationConfig,
    FallbackEngaged,
    Granted,
    Preempted,
    Queued,
    Revoked,
    Source,
)
from hiril.transport.codec import Reject


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


@pytest.fixture()
def clock() -> FakeClock:
    return FakeClock()


def make(clock: FakeClock, *stations: str, **cfg: object) -> Arbiter:
    arb = Arbiter(ArbitrationConfig(**cfg), clock)  # type: ignore[arg-type]
    for s in stations:
        assert arb.station_seen(s, operator=s.upper()) == []
        clock.advance(0.001)  # distinct idle_since: earlier-registered stations are served first
    return arb


def grant_of(events: list) -> Granted:
    grants = [e for e in events if isinstance(e, Granted)]
    assert len(grants) == 1, events
    return grants[0]


def test_request_with_free_station_grants_epoch_one_and_human_drives(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    g = grant_of(arb.request("w0", du=2.0))
    assert (g.station, g.worker, g.epoch) == ("s1", "w0", 1)
    assert arb.control("w0").source is Source.WAITING  # granted, no input yet
    assert arb.on_input("s1", "w0", 1, [0.5, -0.25]) is None
    c = arb.decide("w0")
    assert (c.source, c.action, c.station, c.epoch) == (Source.HUMAN, (0.5, -0.25), "s1", 1)
    assert arb.stats.human_steps == 1


def test_worker_without_request_is_driven_by_rl(clock: FakeClock) -> None:
    assert make(clock, "s1").control("w0").source is Source.RL


def test_silence_revokes_after_lease_timeout_and_not_before(clock: FakeClock) -> None:
    arb = make(clock, "s1", "s2")
    g = grant_of(arb.request("w0", du=1.0))
    arb.on_input(g.station, "w0", g.epoch, [0.0, 0.0])
    clock.advance(0.19)
    assert arb.tick() == []
    assert arb.holder("w0") == (g.station, g.epoch)
    clock.advance(0.02)  # 210 ms of silence
    events = arb.tick()
    revoked = [e for e in events if isinstance(e, Revoked)]
    assert revoked == [Revoked(g.station, "w0", g.epoch, "silence")]
    # ... and reassigned to the other station under a new epoch.
    g2 = grant_of(events)
    assert g2.station != g.station and g2.epoch == g.epoch + 1
    assert arb.stats.revocations == {"silence": 1}


def test_inputs_at_20_hz_keep_the_lease(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    grant_of(arb.request("w0", du=1.0))
    for _ in range(100):  # 5 s at 20 Hz
        assert arb.on_input("s1", "w0", 1, [0.1, 0.1]) is None
        clock.advance(0.05)
        assert arb.tick() == []
    assert arb.holder("w0") == ("s1", 1)


def test_liveliness_loss_revokes_and_reassigns(clock: FakeClock) -> None:
    arb = make(clock, "s1", "s2")
    g = grant_of(arb.request("w0", du=1.0))
    events = arb.station_gone(g.station)
    assert Revoked(g.station, "w0", 1, "liveliness") in events
    assert grant_of(events).station == ({"s1", "s2"} - {g.station}).pop()
    assert not arb.is_known(g.station)


def test_stale_epoch_input_is_dropped_after_the_lease_moved(clock: FakeClock) -> None:
    arb = make(clock, "s1", "s2")
    grant_of(arb.request("w0", du=1.0))  # s1, epoch 1
    clock.advance(0.25)
    g2 = grant_of(arb.tick())  # silence: s2, epoch 2
    assert g2.station == "s2"
    arb.station_seen("s1")  # s1 comes back ...
    assert arb.on_input("s1", "w0", 1, [1.0, 1.0]) is Reject.STALE_EPOCH  # ... with its old epoch
    arb.on_input("s2", "w0", 2, [-0.5, 0.0])
    assert arb.control("w0").action == (-0.5, 0.0)


def test_input_for_a_worker_the_station_does_not_hold_is_rejected(clock: FakeClock) -> None:
    arb = make(clock, "s1", "s2")
    grant_of(arb.request("w0", du=1.0))  # s1 holds w0 epoch 1
    assert arb.on_input("s2", "w0", 1, [0.3, 0.3]) is Reject.NOT_HOLDER
    assert arb.on_input("s2", "w9", 1, [0.3, 0.3]) is Reject.NOT_HOLDER
    assert arb.on_input("ghost", "w0", 1, [0.3, 0.3]) is Reject.UNKNOWN_SENDER
    assert arb.on_handback("s2", "w0", 1) == (Reject.NOT_HOLDER, [])
    assert arb.control("w0").source is Source.WAITING  # nothing from s2 was applied


def test_out_of_range_input_is_not_applied(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    grant_of(arb.request("w0", du=1.0))
    assert arb.on_input("s1", "w0", 1, [0.0, 3.0]) is Reject.OUT_OF_RANGE
    assert arb.control("w0").action is None


def test_pending_takeovers_are_served_by_du_priority(clock: FakeClock) -> None:
    arb = make(clock)
    assert isinstance(arb.request("low", du=0.5)[0], Queued)
    clock.advance(0.01)
    arb.request("high", du=3.0)
    clock.advance(0.01)
    arb.request("mid", du=1.5)
    assert arb.pending() == ["high", "mid", "low"]
    assert grant_of(arb.station_seen("s1")).worker == "high"
    assert grant_of(arb.station_seen("s2")).worker == "mid"
    assert arb.pending() == ["low"]


def test_du_update_of_a_pending_request_changes_its_priority(clock: FakeClock) -> None:
    arb = make(clock)
    arb.request("a", du=2.0)
    arb.request("b", du=1.0)
    arb.request("b", du=5.0)
    assert arb.pending() == ["b", "a"]


def test_no_free_station_waits_then_fallback_drives_and_is_counted(clock: FakeClock) -> None:
    arb = make(clock, max_wait_s=0.5)
    arb.request("w0", du=2.0)
    assert arb.decide("w0").source is Source.WAITING
    clock.advance(0.49)
    assert arb.tick() == []
    clock.advance(0.02)
    events = arb.tick()
    assert len(events) == 1 and isinstance(events[0], FallbackEngaged) and events[0].worker == "w0"
    c = arb.decide("w0")
    assert (c.source, c.action) == (Source.FALLBACK, SAFE_FALLBACK_ACTION)
    assert arb.stats.fallback_engagements == 1 and arb.stats.fallback_steps == 1
    assert arb.fallback_workers() == ["w0"]
    # A station that appears later takes over from the fallback.
    assert grant_of(arb.station_seen("s1")).worker == "w0"
    assert arb.fallback_workers() == []


def test_release_ends_lease_and_frees_the_station_for_the_next_request(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    grant_of(arb.request("w0", du=1.0))
    arb.request("w1", du=0.7)
    events = arb.release("w0")
    assert events[0] == Revoked("s1", "w0", 1, "released")
    assert grant_of(events).worker == "w1"
    assert arb.control("w0").source is Source.RL


def test_handback_returns_worker_to_rl(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    grant_of(arb.request("w0", du=1.0))
    err, events = arb.on_handback("s1", "w0", 1)
    assert err is None and events == [Revoked("s1", "w0", 1, "handback")]
    assert arb.control("w0").source is Source.RL
    assert arb.on_input("s1", "w0", 1, [0.0, 0.0]) is Reject.STALE_EPOCH


def test_preemption_by_higher_rank_tells_both_stations(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    arb.station_seen("boss", rank=1)
    clock.advance(0.001)
    g = grant_of(arb.request("w0", du=1.0))
    assert g.station == "s1"
    err, events = arb.on_preempt("boss", "w0")
    assert err is None
    assert events[0] == Preempted("w0", "s1", "boss", 1, 2)
    assert grant_of(events) == Granted("boss", "w0", 2, g.request_id, 1.0, preempted_from="s1")
    assert arb.on_input("s1", "w0", 1, [0.0, 0.0]) is Reject.STALE_EPOCH
    assert arb.stats.preemptions == 1


def test_preemption_by_equal_rank_or_of_unheld_worker_is_refused(clock: FakeClock) -> None:
    arb = make(clock, "s1", "s2")
    grant_of(arb.request("w0", du=1.0))
    assert arb.on_preempt("s2", "w0") == (Reject.PREEMPT_REFUSED, [])
    assert arb.on_preempt("s2", "w5") == (Reject.PREEMPT_REFUSED, [])
    assert arb.on_preempt("nobody", "w0") == (Reject.UNKNOWN_SENDER, [])
    assert arb.holder("w0") == ("s1", 1)


def test_released_deadman_lets_fallback_drive_then_revokes(clock: FakeClock) -> None:
    arb = make(clock, "s1", deadman_grace_s=0.5)
    grant_of(arb.request("w0", du=1.0))
    arb.on_input("s1", "w0", 1, [0.4, 0.4], active=False)
    assert arb.control("w0").source is Source.FALLBACK
    for _ in range(10):  # heartbeats keep coming, dead-man still released
        clock.advance(0.05)
        arb.on_input("s1", "w0", 1, [0.4, 0.4], active=False)
        assert arb.tick() == []
    clock.advance(0.05)
    arb.on_input("s1", "w0", 1, [0.4, 0.4], active=False)
    assert Revoked("s1", "w0", 1, "deadman") in arb.tick()


def test_silent_station_is_not_reassigned_until_it_reports_again(clock: FakeClock) -> None:
    arb = make(clock, "s1")
    grant_of(arb.request("w0", du=1.0))
    clock.advance(0.3)
    assert [e for e in arb.tick() if isinstance(e, Granted)] == []
    assert arb.pending() == ["w0"]
    assert grant_of(arb.station_seen("s1")).epoch == 2


def test_station_with_stale_status_or_not_ready_gets_no_takeover(clock: FakeClock) -> None:
    arb = make(clock, "s1", station_timeout_s=1.0)
    arb.station_seen("s2", ready=False)
    clock.advance(1.5)
    assert isinstance(arb.request("w0", du=1.0)[0], Queued)


def test_config_validation_says_what_to_fix() -> None:
    with pytest.raises(ValueError, match="lease_timeout_s"):
        ArbitrationConfig(lease_timeout_s=0.05, min_input_hz=20)
    with pytest.raises(ValueError, match="max_wait_s"):
        ArbitrationConfig(max_wait_s=-1)
    with pytest.raises(TypeError, match="ArbitrationConfig"):
        Arbiter({}, lambda: 0.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fallback_action"):
        Arbiter(ArbitrationConfig(), lambda: 0.0, fallback_action=(0.0, 2.0))


def test_arbitration_imports_no_zenoh() -> None:
    code = "import sys, hiril.gate.arbitration; print(any(m.split('.')[0] == 'zenoh' for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
