"""Takeover protocol end to end over a real router: StationDesk (gate side) + StationClient
processes (spawned), real liveliness, real kills and stops. Bounded waits everywhere."""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import signal
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from hiril.gate.arbitration import Arbiter, ArbitrationConfig, Revoked, Source
from hiril.gate.desk import StationDesk
from hiril.router import RouterProcess
from hiril.transport.codec import encode
from hiril.transport.keys import Keys
from hiril.transport.messages import LeaseGrant, LeaseRevoke, OperatorInput, Preemption, StationStatus
from hiril.transport.session import Node
from hiril.transport.station import StationClient

WAIT = 15.0
STEER = {"s1": 0.5, "s2": -0.5}


def station_main(endpoint: str, run: str, sid: str, rank: int, cmds: Any, reports: Any) -> None:
    """A station process: constant action, reports every lease notice, obeys simple commands."""
    client = StationClient(Node.connect(endpoint, Keys(run), "station", sid), operator=sid, kind="expert", rank=rank)
    client.set_input([STEER.get(sid, 0.0), 0.2], active=True)
    client.start()
    reports.put(("ready", sid))
    try:
        while True:
            for n in client.events(timeout=0.02):
                if isinstance(n, LeaseGrant):
                    reports.put(("grant", sid, n.worker, n.epoch))
                elif isinstance(n, LeaseRevoke):
                    reports.put(("revoke", sid, n.worker, n.epoch, n.reason))
                elif isinstance(n, Preemption):
                    reports.put(("preemption", sid, n.worker, n.from_station, n.to_station))
            try:
                cmd = cmds.get_nowait()
            except queue.Empty:
                continue
            if cmd[0] == "stop":
                break
            if cmd[0] == "handback":
                client.handback()
            elif cmd[0] == "preempt":
                client.request_preemption(cmd[1])
    finally:
        client.close()


class Stack:
    def __init__(self, router: RouterProcess, run: str, **cfg: Any) -> None:
        self.keys = Keys(run)
        self.ctx = mp.get_context("spawn")
        self.reports: Any = self.ctx.Queue()
        self.node = Node.connect(router.endpoint, self.keys, "gate", "g0")
        self.desk = StationDesk(self.node, Arbiter(ArbitrationConfig(**cfg), time.monotonic), tau=1.0)
        self.procs: dict[str, Any] = {}
        self.cmds: dict[str, Any] = {}
        self.endpoint = router.endpoint
        self.events: list[Any] = []

    def start_station(self, sid: str, rank: int = 0) -> None:
        self.cmds[sid] = self.ctx.Queue()
        p = self.ctx.Process(target=station_main, args=(self.endpoint, self.keys.run, sid, rank, self.cmds[sid],
                                                        self.reports), daemon=True)
        p.start()
        self.procs[sid] = p
        self.wait_report(lambda r: r == ("ready", sid))
        self.pump_until(lambda: self.desk.arbiter.is_known(sid))

    def pump_until(self, cond: Callable[[], bool], timeout: float = WAIT) -> float:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.events += self.desk.poll()
            if cond():
                return time.monotonic()
            time.sleep(0.002)
        raise AssertionError("condition not reached in time")

    def wait_report(self, match: Callable[[tuple], bool], timeout: float = WAIT) -> tuple:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.events += self.desk.poll()
            try:
                r = self.reports.get(timeout=0.01)
            except queue.Empty:
                continue
            if match(r):
                return r
        raise AssertionError("expected report never came")

    def close(self) -> None:
        for sid, p in self.procs.items():
            if p.is_alive():
                self.cmds[sid].put(("stop",))
        for p in self.procs.values():
            p.join(10)
            if p.is_alive():
                p.kill()
                p.join(5)
        self.node.close()


@pytest.fixture()
def stack(router: RouterProcess, request: pytest.FixtureRequest) -> Iterator[Stack]:
    s = Stack(router, request.node.name.replace("_", "-")[:60])
    try:
        yield s
    finally:
        s.close()


def take(stack: Stack, worker: str = "w0") -> str:
    """Request a takeover and wait until a station's input drives the worker; returns the holder."""
    stack.desk.request(worker, du=2.0)
    stack.pump_until(lambda: stack.desk.control(worker).source is Source.HUMAN)
    return stack.desk.control(worker).station


def test_granted_station_drives_with_its_own_action(stack: Stack) -> None:
    stack.start_station("s1")
    holder = take(stack)
    c = stack.desk.control("w0")
    assert holder == "s1" and c.action == (STEER["s1"], 0.2) and c.epoch == 1
    stack.wait_report(lambda r: r == ("grant", "s1", "w0", 1))


def test_killed_holder_is_revoked_within_300_ms_and_the_other_station_takes_over(stack: Stack) -> None:
    stack.start_station("s1")
    stack.start_station("s2")
    holder = take(stack)
    other = ({"s1", "s2"} - {holder}).pop()
    t_kill = time.monotonic()
    os.kill(stack.procs[holder].pid, signal.SIGKILL)
    t_revoked = stack.pump_until(lambda: stack.desk.arbiter.holder("w0") is None
                                 or stack.desk.arbiter.holder("w0")[0] == other)
    revokes = [e for e in stack.events if isinstance(e, Revoked)]
    assert revokes and revokes[0].station == holder and revokes[0].reason in ("liveliness", "silence")
    print(f"revoked ({revokes[0].reason}) {1e3 * (t_revoked - t_kill):.1f} ms after SIGKILL")
    assert t_revoked - t_kill <= 0.3, f"lease revoked {1e3 * (t_revoked - t_kill):.0f} ms after the kill"
    stack.pump_until(lambda: stack.desk.control("w0").source is Source.HUMAN)
    assert stack.desk.control("w0").action == (STEER[other], 0.2)
    assert stack.desk.control("w0").epoch == 2


def test_stopped_holder_loses_lease_by_silence_and_its_late_inputs_are_stale(stack: Stack) -> None:
    stack.start_station("s1")
    stack.start_station("s2")
    holder = take(stack)
    other = ({"s1", "s2"} - {holder}).pop()
    os.kill(stack.procs[holder].pid, signal.SIGSTOP)
    try:
        stack.pump_until(lambda: stack.desk.control("w0").station == other
                         and stack.desk.control("w0").source is Source.HUMAN)
    finally:
        os.kill(stack.procs[holder].pid, signal.SIGCONT)
    assert any(isinstance(e, Revoked) and e.reason == "silence" and e.station == holder for e in stack.events)
    stack.wait_report(lambda r: r[:2] == ("revoke", holder) and r[-1] == "silence")
    # Whatever it sent on waking (old epoch) was not applied.
    t_end = time.monotonic() + 0.3
    while time.monotonic() < t_end:
        stack.events += stack.desk.poll()
        assert stack.desk.control("w0").action == (STEER[other], 0.2)
        time.sleep(0.01)


def test_input_with_the_epoch_of_an_ended_lease_is_stale_and_not_applied(stack: Stack) -> None:
    k = stack.keys
    with Node.connect(stack.endpoint, k, "station", "s3") as s3:  # a hand-driven station
        s3.announce()
        s3.publish(k.station_status("s3"), StationStatus(sender="s3", operator="three"))
        stack.pump_until(lambda: stack.desk.arbiter.is_known("s3"))
        stack.desk.request("w0", du=2.0)
        assert stack.desk.arbiter.holder("w0") == ("s3", 1)
        s3.publish(k.station_input("s3"), OperatorInput(sender="s3", worker="w0", epoch=1, seq=1, action=[0.9, 0.0]))
        stack.pump_until(lambda: stack.desk.control("w0").action == (0.9, 0.0))
        stack.start_station("s1")
        # s3 goes silent: revoked after 200 ms, s1 takes over under epoch 2.
        stack.pump_until(lambda: stack.desk.control("w0").station == "s1"
                         and stack.desk.control("w0").source is Source.HUMAN)
        s3.publish(k.station_input("s3"), OperatorInput(sender="s3", worker="w0", epoch=1, seq=2, action=[-0.9, 0.0]))
        stack.pump_until(lambda: stack.desk.metrics()["transport/rejected/stale_epoch"] == 1)
        assert stack.desk.control("w0").action == (STEER["s1"], 0.2)


def test_preemption_by_higher_rank_tells_both_stations(stack: Stack) -> None:
    stack.start_station("s1")
    holder = take(stack)
    stack.start_station("s2", rank=1)
    stack.cmds["s2"].put(("preempt", "w0"))
    stack.pump_until(lambda: stack.desk.control("w0").station == "s2"
                     and stack.desk.control("w0").source is Source.HUMAN)
    told: set[str] = set()

    def both_told(r: tuple) -> bool:
        if r[0] == "preemption" and r[2:] == ("w0", holder, "s2"):
            told.add(r[1])
        return told == {holder, "s2"}

    stack.wait_report(both_told)
    assert told == {"s1", "s2"}
    assert stack.desk.arbiter.stats.preemptions == 1


def test_handback_returns_the_worker_to_rl(stack: Stack) -> None:
    stack.start_station("s1")
    take(stack)
    stack.cmds["s1"].put(("handback",))
    stack.pump_until(lambda: stack.desk.control("w0").source is Source.RL)
    assert stack.desk.arbiter.stats.revocations.get("handback") == 1


def test_no_station_waits_then_fallback_and_it_is_counted(stack: Stack) -> None:
    stack.desk.request("w0", du=3.0)
    assert stack.desk.decide("w0").source is Source.WAITING
    stack.pump_until(lambda: stack.desk.control("w0").source is Source.FALLBACK, timeout=5)
    assert stack.desk.decide("w0").source is Source.FALLBACK
    m = stack.desk.metrics()
    assert m["human/fallback_engagements"] == 1 and m["human/fallback_steps"] == 1


def test_wire_rejections_at_the_desk_are_counted_in_metrics(stack: Stack) -> None:
    stack.start_station("s1")
    take(stack)
    k = stack.keys
    with Node.connect(stack.endpoint, k, "station", "s3") as s3, Node.connect(stack.endpoint, k, "station", "s4") as s4:
        s3.announce()  # s3 is known (token + status) but holds nothing; s4 has no token
        s3.publish(k.station_status("s3"), StationStatus(sender="s3", operator="three"))
        stack.pump_until(lambda: stack.desk.arbiter.is_known("s3"))
        s3.publish(k.station_input("s3"), OperatorInput(sender="s3", worker="w0", epoch=1, seq=1, action=[1.0, 1.0]))
        s3.publish(k.station_input("s3"), OperatorInput(sender="s3", worker="w0", epoch=1, seq=2, action=[9.0, 0.0]))
        s3.publish(k.station_input("s3"), encode(OperatorInput(
            sender="s1", worker="w0", epoch=1, seq=3, action=[1.0, 1.0])))  # spoofing s1 on s3's key
        s4.publish(k.station_input("s4"), OperatorInput(sender="s4", worker="w0", epoch=1, seq=1, action=[1.0, 1.0]))
        s3.publish(k.station_input("s3"), b"\x00garbage")
        want = {"not_holder": 1, "out_of_range": 1, "sender_mismatch": 1, "unknown_sender": 1, "undecodable": 1}
        stack.pump_until(lambda: all(stack.desk.metrics()[f"transport/rejected/{r}"] >= n for r, n in want.items()),
                         timeout=5)
    assert stack.desk.control("w0").action == (STEER["s1"], 0.2)  # none of it was applied
    assert stack.desk.control("w0").station == "s1"


def test_station_client_refuses_bad_setup_and_bad_actions(router: RouterProcess) -> None:
    k = Keys("client-args")
    with Node.connect(router.endpoint, k, "gate", "g0") as gate:
        with pytest.raises(ValueError, match="role 'station'"):
            StationClient(gate, operator="x")
    node = Node.connect(router.endpoint, k, "station", "s1")
    try:
        with pytest.raises(ValueError, match=">= 20 Hz"):
            StationClient(node, operator="x", input_hz=10)
        client = StationClient(node, operator="x")
        with pytest.raises(ValueError, match="outside"):
            client.set_input([0.0, 1.5])
        with pytest.raises(ValueError, match="NaN"):
            client.set_input([float("nan"), 0.0])
        assert client.handback() is False  # holds nothing
    finally:
        node.close()
