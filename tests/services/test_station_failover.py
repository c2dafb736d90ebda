"""Waiting for a station, and killing one mid-takeover (real processes, router on 127.0.0.1).

Two sim workers and tau_risk = 0, so every step wants a human and a station, once
granted, holds its worker for the whole episode. First with one station: the other
worker waits (then the fallback drives) without stalling the held one. Then a second
station joins and whichever station drives is SIGKILLed at the moment its command is seen."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from stack_helpers import Stack, decode_log, wait_until

from hiril.transport.messages import Transition

pytestmark = pytest.mark.timeout(360)

REVOKES = ("human/revoked/liveliness", "human/revoked/silence")


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("failover") / "run", sims=2, stations=1, tau=0.0, time_limit_s=20.0,
               learner_args=("--no-train",), mode="peer") as s:  # peer mode: the services link directly
        yield s


def test_a_worker_waiting_for_a_station_does_not_stall_the_others(one_worker: Stack) -> None:
    """With one station busy, a worker whose episode starts waits max_wait_s for it, then the fallback
    drives; over that wait the other worker keeps stepping. A wait is read from the commands: a gap
    that ends in a fallback step, begun while the other worker was stepping (not waiting itself, as
    both do before the station is up). Were the wait to block the gate, the other worker would take
    no step in any of them; the majority rule leaves room for a loaded machine pausing every process."""
    w = one_worker.watch

    def waits() -> list[tuple[str, int]] | None:
        cmds = [(t, wid, c) for t, wid, c in w.commands() if not c.reset]
        out = []
        for wid in ("sim-0", "sim-1"):
            mine = [(t, c) for t, x, c in cmds if x == wid]
            for (t0, _), (t1, c1) in zip(mine, mine[1:]):
                if c1.source != "fallback" or t1 - t0 < 0.25:  # not a wait for a station (max_wait_s 0.3 s)
                    continue
                if any(x != wid and t0 - 0.15 <= t <= t0 for t, x, _ in cmds):  # the other was stepping
                    out.append((wid, sum(1 for t, x, _ in cmds if x != wid and t0 < t < t1)))
        return out if len(out) >= 3 else None
    found = wait_until(waits, 120, "three waits for the busy station")
    assert sum(others >= 3 for _, others in found) > len(found) / 2, found


def test_killed_station_lease_revoked_and_takeover_moves_on(one_worker: Stack) -> None:
    stack, w = one_worker, one_worker.watch
    if "op-1" not in stack.procs:  # a second station: the one the takeover moves on to
        stack.start("op-1", "hiril.operator", ["--station-id", "op-1", "--model", "expert", "--seed", "1"])
    wait_until(lambda: sum(1 for _, _, c in w.commands() if c.source == "human") >= 20, 60, "human steps")
    victim = worker = None
    deadline = time.monotonic() + 30
    while victim is None and time.monotonic() < deadline:
        t_recv, wid, c = w.commands()[-1]
        if c.source == "human" and c.step >= 1 and time.monotonic() - t_recv < 0.05:
            victim, worker = c.station, wid  # the holder, caught mid-episode (it keeps the lease to the end)
        else:
            time.sleep(0.003)
    assert victim in ("op-0", "op-1")
    other = {"op-0": "op-1", "op-1": "op-0"}[victim]
    before = w.latest("gate-0")
    n_before = sum(before.get(k, 0) for k in REVOKES)
    stack.procs[victim].kill()
    kill_ns = time.time_ns()

    def revoked_at() -> int | None:
        for m in w.history("gate-0"):
            if m.t_ns > kill_ns and sum(m.values.get(k, 0) for k in REVOKES) > n_before:
                return m.t_ns
        return None
    t_rev = wait_until(revoked_at, 10, "the gate to revoke the dead station's lease")
    # Revoked within 300 ms; the metric that shows it is published every 100 ms.
    assert (t_rev - kill_ns) / 1e6 <= 300 + 100
    wait_until(lambda: any(c.t_ns > kill_ns and c.station == other for _, _, c in w.commands()), 10,
               "the other station to drive on")
    time.sleep(0.5)
    cmds = [c for _, _, c in w.commands() if not c.reset]
    assert not [c for c in cmds if c.station == victim and c.t_ns > kill_ns + 300e6]
    # The dead station's worker goes to the other station or the fallback.
    first_after = next(c for _, wid, c in w.commands() if wid == worker and c.t_ns > kill_ns and c.station != victim)
    assert (first_after.source, first_after.station) in (("human", other), ("fallback", ""))

    # No transition lost or mislabelled: steps contiguous, labels = the commands that drove them.
    sent = w.latest("gate-0")["gate/transitions"]
    wait_until(lambda: w.latest("learner-0").get("learner/received", 0) >= sent, 30, "the learner to catch up")
    trs = [m for m in decode_log(stack.run_dir / "transitions.log") if isinstance(m, Transition)]
    cmd_at = {(wid, c.episode, c.step): c for _, wid, c in w.commands() if not c.reset}
    by_ep: dict[tuple[str, int], list[int]] = {}
    checked = 0
    for t in trs:
        by_ep.setdefault((t.worker, t.episode), []).append(t.step)
        c = cmd_at.get((t.worker, t.episode, t.step))  # None only for steps before the test subscribed
        if c is not None:
            assert (t.source, t.station, t.action) == (c.source, c.station, c.action), (t.episode, t.step)
            checked += 1
    assert checked >= 20
    for ep, steps in by_ep.items():
        assert steps == list(range(len(steps))), ep
    assert any(t.station == victim for t in trs) and any(t.station == other and t.t_ns > kill_ns for t in trs)
