"""Real router subprocess + real zenoh client sessions on 127.0.0.1, bounded waits."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time

import msgspec
import numpy as np
import pytest
from waiting import wait_until

from hiril.router import RouterProcess, start_router
from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter, encode
from hiril.transport.keys import Keys
from hiril.transport.messages import (
    SCHEMA_VERSION,
    OperatorInput,
    StationMessage,
    StepObs,
    obs_from_bytes,
    obs_to_bytes,
)
from hiril.transport.session import Node, QueueSubscriber, open_client

WAIT = 10.0  # s, upper bound of every wait on the network


def _settle(node: Node, sub_key: str, probe: QueueSubscriber, pub: Node) -> None:
    """Publish probes until the subscription is routed (declarations propagate asynchronously)."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        pub.publish(sub_key, b"probe")
        if probe.get(timeout=0.05) is not None:
            while probe.get(timeout=0.2) is not None:  # let in-flight probes land
                pass
            return
    raise AssertionError(f"subscription on {sub_key} never became routed")


def test_pub_sub_round_trip_through_router(router: RouterProcess) -> None:
    keys = Keys("rt")
    with Node.connect(router.endpoint, keys, "sim", "w0") as a, Node.connect(router.endpoint, keys, "gate", "g0") as b:
        at_gate = b.subscribe(keys.obs("w0"))
        at_sim = a.subscribe(keys.cmd("w0"))
        _settle(b, keys.obs("w0"), at_gate, a)
        _settle(a, keys.cmd("w0"), at_sim, b)
        obs, shape = obs_to_bytes(np.linspace(-1, 1, 48, dtype=np.float32))
        sent = StepObs(sender="w0", episode=0, step=1, obs=obs, obs_shape=shape, scene={"ego": {"x": 1.0}})
        a.publish(keys.obs("w0"), sent)
        got = at_gate.get(timeout=WAIT)
        assert got is not None and got.key == keys.obs("w0")
        msg = Decoder(StepObs).decode(got.payload, expected_sender=keys.chunk(got.key, 1))
        assert msg == sent
        np.testing.assert_array_equal(obs_from_bytes(msg.obs, msg.obs_shape), np.linspace(-1, 1, 48, dtype=np.float32))
        b.publish(keys.cmd("w0"), b"reply")
        back = at_sim.get(timeout=WAIT)
        assert back is not None and back.payload == b"reply"


def _hold_token(endpoint: str, run: str, ident: str, ready: mp.synchronize.Event) -> None:
    node = Node.connect(endpoint, Keys(run), "station", ident)
    node.announce()
    ready.set()
    time.sleep(60)  # killed by the test long before this
    node.close()


def _wait_alive(q: QueueSubscriber, key: str, kind: str) -> float:
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        item = q.get(timeout=deadline - time.monotonic())
        if item is not None and item.key == key and item.kind == kind:
            return item.t_recv
    raise AssertionError(f"no liveliness {kind} for {key} within {WAIT} s")


def test_liveliness_token_appears_and_disappears_when_its_process_is_killed(router: RouterProcess) -> None:
    keys = Keys("live")
    ctx = mp.get_context("spawn")
    with Node.connect(router.endpoint, keys, "gate", "g0") as gate:
        alive = gate.watch_alive("station")
        ready = ctx.Event()
        proc = ctx.Process(target=_hold_token, args=(router.endpoint, "live", "s-killed", ready), daemon=True)
        proc.start()
        try:
            assert ready.wait(30), "child never connected"
            _wait_alive(alive, keys.alive("station", "s-killed"), "put")
            t_kill = time.monotonic()
            os.kill(proc.pid, signal.SIGKILL)
            t_gone = _wait_alive(alive, keys.alive("station", "s-killed"), "delete")
            assert t_gone - t_kill < WAIT
        finally:
            proc.kill()
            proc.join(10)


def test_present_tokens_are_reported_on_subscribe_and_clean_close_removes_them(router: RouterProcess) -> None:
    keys = Keys("hist")
    station = Node.connect(router.endpoint, keys, "station", "s1")
    station.announce()
    with Node.connect(router.endpoint, keys, "gate", "g0") as gate:
        alive = gate.watch_alive()  # history=True: the existing token shows up
        _wait_alive(alive, keys.alive("station", "s1"), "put")
        station.close()
        _wait_alive(alive, keys.alive("station", "s1"), "delete")
        assert station.session.is_closed()


def test_each_bad_message_case_is_rejected_and_counted_over_the_wire(router: RouterProcess) -> None:
    keys = Keys("rej")
    known = {"s1"}
    counter = RejectionCounter()
    decoder = Decoder(StationMessage, counter=counter, is_known_sender=known.__contains__)
    good = OperatorInput(sender="s1", worker="w0", epoch=1, seq=0, action=[0.2, -0.2])
    cases = [
        (encode(OperatorInput(sender="s1", worker="w0", epoch=1, seq=1, action=[0.0, 0.0], schema=SCHEMA_VERSION + 1)),
         Reject.SCHEMA_VERSION),
        (b"\xc1not msgpack", Reject.UNDECODABLE),
        (msgspec.msgpack.encode({"t": "operator_input", "schema": SCHEMA_VERSION, "sender": "s1"}), Reject.UNDECODABLE),
        (encode(OperatorInput(sender="s1", worker="w0", epoch=1, seq=2, action=[float("nan"), 0.0])),
         Reject.NON_FINITE),
        (encode(OperatorInput(sender="s1", worker="w0", epoch=1, seq=3, action=[0.0, float("inf")])),
         Reject.NON_FINITE),
        (encode(OperatorInput(sender="s1", worker="w0", epoch=1, seq=4, action=[1.5, 0.0])), Reject.OUT_OF_RANGE),
        (encode(OperatorInput(sender="s9", worker="w0", epoch=1, seq=5, action=[0.0, 0.0])), Reject.SENDER_MISMATCH),
    ]
    with Node.connect(router.endpoint, keys, "station", "s1") as st, \
            Node.connect(router.endpoint, keys, "gate", "g0") as gate:
        inbox = gate.subscribe(keys.station_input_all)
        _settle(gate, keys.station_input("s1"), inbox, st)
        for payload, _ in cases:
            st.publish(keys.station_input("s1"), payload)
        # An unknown station on its own key.
        with Node.connect(router.endpoint, keys, "station", "s9") as intruder:
            intruder.publish(keys.station_input("s9"), encode(OperatorInput(
                sender="s9", worker="w0", epoch=1, seq=0, action=[0.0, 0.0])))
            st.publish(keys.station_input("s1"), encode(good))
            results = []
            deadline = time.monotonic() + WAIT
            while len(results) < len(cases) + 2 and time.monotonic() < deadline:
                item = inbox.get(timeout=0.2)
                if item is not None:
                    results.append(decoder.decode(item.payload, key=item.key, expected_sender=keys.chunk(item.key, 1)))
    assert len(results) == len(cases) + 2
    accepted = [r for r in results if not isinstance(r, Rejected)]
    assert accepted == [good]
    for reason in {r for _, r in cases} | {Reject.UNKNOWN_SENDER}:
        expected = sum(1 for _, r in cases if r is reason) + (reason is Reject.UNKNOWN_SENDER)
        assert counter.count(reason) == expected, reason
    assert counter.as_metrics()["transport/rejected/total"] == len(cases) + 1


def test_bounded_queue_drops_oldest_and_counts(router: RouterProcess) -> None:
    keys = Keys("bq")
    with Node.connect(router.endpoint, keys, "sim", "w0") as a, Node.connect(router.endpoint, keys, "gate", "g0") as b:
        probe = b.subscribe(keys.obs("w0"), capacity=4)
        _settle(b, keys.obs("w0"), probe, a)  # Node.publish blocks, never drops, by default
        received0, dropped0 = probe.received, probe.dropped
        for i in range(50):
            a.publish(keys.obs("w0"), i.to_bytes(2, "big"))
        deadline = time.monotonic() + WAIT
        while probe.received < received0 + 50 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert probe.received == received0 + 50
        items = probe.drain()
        assert [int.from_bytes(x.payload, "big") for x in items] == [46, 47, 48, 49]
        assert probe.dropped - dropped0 == 46


def test_a_spinning_get_takes_a_sample_published_meanwhile_and_keeps_to_its_timeout(router: RouterProcess) -> None:
    keys = Keys("spin")
    with Node.connect(router.endpoint, keys, "sim", "w0") as a, Node.connect(router.endpoint, keys, "gate", "g0") as b:
        q = b.subscribe(keys.obs("w0"))
        _settle(b, keys.obs("w0"), q, a)
        timer = threading.Timer(0.05, a.publish, (keys.obs("w0"), b"late"))
        timer.start()
        t0 = time.perf_counter()
        got = q.get(timeout=WAIT, spin_s=WAIT)  # the whole wait spins: the callback must still run
        took = time.perf_counter() - t0
        timer.join()
        assert got is not None and got.payload == b"late" and 0.04 <= took < WAIT / 2
        t0 = time.perf_counter()
        assert q.get(timeout=0.08, spin_s=0.03) is None  # spin, then sleep the rest of the timeout
        assert 0.075 <= time.perf_counter() - t0 < 2.0
        t0 = time.perf_counter()
        assert q.get(timeout=0.03, spin_s=5.0) is None  # the spin never outlasts the timeout
        assert time.perf_counter() - t0 < 1.0
        with pytest.raises(ValueError, match="spin_s must be >= 0"):
            q.get(timeout=0.01, spin_s=-1.0)


def test_open_client_without_router_fails_with_a_clear_error_in_bounded_time(free_endpoint: str) -> None:
    endpoint = free_endpoint
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="python -m hiril.router --listen"):
        open_client(endpoint, timeout_s=0.5)
    assert time.monotonic() - t0 < WAIT


def test_router_cli_exits_cleanly_on_sigterm_and_refuses_a_taken_port(router: RouterProcess,
                                                                        free_endpoint: str) -> None:
    busy = subprocess.run(
        [sys.executable, "-m", "hiril.router", "--listen", router.endpoint],
        capture_output=True, text=True, timeout=60,
    )
    assert busy.returncode == 2 and "cannot listen" in busy.stderr
    bad = subprocess.run([sys.executable, "-m", "hiril.router", "--listen", "127.0.0.1:7447"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "PROTO/HOST:PORT" in bad.stderr
    other = start_router(free_endpoint, timeout_s=30)
    assert other.stop(timeout_s=10) == 0


def test_queryable_served_from_a_polling_thread_answers_get(router: RouterProcess) -> None:
    keys = Keys("query")
    blob = bytes(range(256)) * 64
    with Node.connect(router.endpoint, keys, "learner", "l0") as learner, \
            Node.connect(router.endpoint, keys, "gate", "g0") as gate:
        queryable = learner.serve(keys.weights_blob)
        stop = threading.Event()

        def serve() -> None:
            while not stop.is_set():
                q = queryable.try_recv()
                if q is None:
                    time.sleep(0.005)
                    continue
                with q:
                    q.reply(keys.weights_blob, blob)

        t = threading.Thread(target=serve, daemon=True)
        t.start()
        try:
            deadline = time.monotonic() + WAIT
            got: list[bytes] = []
            while not got and time.monotonic() < deadline:  # until the queryable is routed
                got = gate.get(keys.weights_blob, timeout_s=1.0)
            assert got == [blob]
        finally:
            stop.set()
            t.join(5)


def test_peers_link_directly_and_get_every_sample_once(router: RouterProcess) -> None:
    """Peer mode: two peers of a run, told of each other by the router's gossip, open a direct
    link (the step loop skips the router) and still see each sample exactly once, in order; a
    client on the same key gets them once too (through the router)."""
    keys = Keys("peer")
    with Node.connect(router.endpoint, keys, "sim", "w0", mode="peer") as a, \
            Node.connect(router.endpoint, keys, "gate", "g0", mode="peer") as b, \
            Node.connect(router.endpoint, keys, "station", "s0") as c:
        zid_b = str(b.session.info.zid())
        wait_until(lambda: zid_b in {str(z) for z in a.session.info.peers_zid()}, WAIT,
                   "a direct link between the peers", poll_s=0.02)
        at_b, at_c = b.subscribe(keys.obs("w0"), capacity=4096), c.subscribe(keys.obs("w0"), capacity=4096)
        probe_c = c.subscribe(keys.obs("w0") + "/probe")
        _settle(c, keys.obs("w0") + "/probe", probe_c, a)
        _settle(b, keys.obs("w0"), at_b, a)
        at_c.drain()
        for i in range(300):
            a.publish(keys.obs("w0"), i.to_bytes(4, "big"))
        for q in (at_b, at_c):
            got: list[int] = []
            deadline = time.monotonic() + WAIT
            while len(got) < 300 and time.monotonic() < deadline:
                it = q.get(timeout=0.2)
                if it is not None:
                    got.append(int.from_bytes(it.payload, "big"))
            time.sleep(0.3)  # a duplicate would land by now
            got += [int.from_bytes(it.payload, "big") for it in q.drain()]
            assert got == list(range(300))


def test_peer_mode_refuses_a_secured_config_without_a_listen_endpoint(tmp_path, monkeypatch) -> None:
    from hiril.transport.session import peer_config, session_config

    cfg = tmp_path / "client.json5"
    cfg.write_text("{}")
    monkeypatch.setenv("HIRIL_ZENOH_CONFIG", str(cfg))
    with pytest.raises(ValueError, match="--zenoh-listen"):
        peer_config("tls/127.0.0.1:7447")
    peer_config("tls/127.0.0.1:7447", "tls/127.0.0.1:0")  # told where: allowed
    with pytest.raises(ValueError, match="one of client, peer"):
        session_config("tcp/127.0.0.1:7447", "router")


def test_peer_without_a_router_fails_with_a_clear_error_in_bounded_time(free_endpoint: str) -> None:
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="no Zenoh router answered"):
        open_client(free_endpoint, timeout_s=1.0, mode="peer")
    assert time.monotonic() - t0 < 5.0
