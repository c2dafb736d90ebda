"""Two routers linked router to router (``hiril.router --connect``), as one router per site.

Real ``hiril.router`` subprocesses on free loopback ports: B is started with ``--connect`` to A.
A client session of A's and a client session of B's exchange samples both ways (each session
knows only its own router; a third, unlinked router hears nothing), and the link comes back by
itself when A is killed and a new A starts on the same port. Every wait is bounded; a sample
is re-published until it arrives, since the link and the subscriptions' declarations come up
in the background.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest
from stack_helpers import free_port, wait_until

from hiril.router import RouterArgs, RouterProcess, check_link, main, start_router
from hiril.transport.keys import Keys
from hiril.transport.session import Node, router_config
from hiril.up.stack import UpConfig

pytestmark = pytest.mark.timeout(180)

KEYS = Keys("link")


def _endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture(scope="module")
def routers() -> Iterator[dict[str, RouterProcess]]:
    a = start_router(_endpoint(), timeout_s=30)
    try:
        b = start_router(_endpoint(), timeout_s=30, connect=(a.endpoint,))
    except BaseException:
        a.stop()
        raise
    out = {"a": a, "b": b}
    try:
        yield out
    finally:
        for r in reversed(list(out.values())):
            r.stop()


def _delivered(sender: Node, receiver: Node, key: str, timeout_s: float = 30.0) -> bytes:
    """Publish on ``key`` from ``sender`` (again each poll) until ``receiver``'s subscription has a sample."""
    q = receiver.subscribe(key, capacity=1024)
    n = [0]

    def arrived() -> bytes | None:
        n[0] += 1
        sender.publish(key, f"sample {n[0]}".encode())
        item = q.get(timeout=0.1)
        return item.payload if item is not None else None

    return wait_until(arrived, timeout_s, f"a sample on {key} across the router link", poll_s=0.1)


@pytest.mark.parametrize("direction", ["a_to_b", "b_to_a"])
def test_a_client_of_one_router_reaches_a_client_of_the_linked_router(routers: dict[str, RouterProcess],
                                                                        direction: str) -> None:
    src, dst = ("a", "b") if direction == "a_to_b" else ("b", "a")
    with Node.connect(routers[src].endpoint, KEYS, "station", f"on-{src}") as tx, \
            Node.connect(routers[dst].endpoint, KEYS, "station", f"on-{dst}") as rx:
        payload = _delivered(tx, rx, f"{KEYS.root}/test/{direction}")
        assert payload.startswith(b"sample ")


def test_without_the_link_a_client_of_another_router_hears_nothing(routers: dict[str, RouterProcess]) -> None:
    """The control: a router not linked to A carries none of A's samples (so the tests above rely on --connect)."""
    with start_router(_endpoint(), timeout_s=30) as c, \
            Node.connect(routers["a"].endpoint, KEYS, "station", "on-a-ctl") as tx, \
            Node.connect(c.endpoint, KEYS, "station", "on-c") as rx:
        key = f"{KEYS.root}/test/unlinked"
        q = rx.subscribe(key)
        for i in range(20):
            tx.publish(key, f"sample {i}".encode())
            assert q.get(timeout=0.1) is None


def test_the_link_comes_back_when_the_other_router_restarts(routers: dict[str, RouterProcess]) -> None:
    """B keeps trying its --connect: A killed (SIGKILL) and started again on its port is linked again."""
    a = routers["a"]
    a.proc.send_signal(signal.SIGKILL)
    a.proc.wait(10)
    routers["a"] = start_router(a.endpoint, timeout_s=30)  # the fixture stops the new one
    with Node.connect(routers["a"].endpoint, KEYS, "station", "on-a2") as tx, \
            Node.connect(routers["b"].endpoint, KEYS, "station", "on-b2") as rx:
        assert _delivered(tx, rx, f"{KEYS.root}/test/after-restart", timeout_s=60).startswith(b"sample ")
        assert _delivered(rx, tx, f"{KEYS.root}/test/after-restart-back", timeout_s=60).startswith(b"sample ")


def test_a_bad_connect_is_refused_with_what_to_change(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:  # tyro reports the config's ValueError and exits 2
        main(["--connect", "127.0.0.1:7447"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--connect" in err and "PROTO/HOST:PORT" in err
    with pytest.raises(ValueError, match="this router's own --listen"):
        RouterArgs(listen=("tcp/127.0.0.1:7447",), connect=("tcp/127.0.0.1:7447",))
    with pytest.raises(ValueError, match="without TLS"):  # the run in clear to another machine
        RouterArgs(connect=("tcp/10.1.2.3:7447",))
    assert RouterArgs(connect=("tcp/10.1.2.3:7447",), insecure=True).connect == ("tcp/10.1.2.3:7447",)
    assert check_link("tcp/127.0.0.1:7448") == "tcp/127.0.0.1:7448"
    with pytest.raises(ValueError, match="PROTO/HOST:PORT"):
        router_config("tcp/127.0.0.1:7447", ["tcp/127.0.0.1"])
    with pytest.raises(ValueError, match="without TLS"):  # hiril.up's embedded router: the same rules
        UpConfig(connect=("tcp/10.1.2.3:7447",))
    with pytest.raises(ValueError, match="own --listen"):
        UpConfig(listen="tcp/127.0.0.1:7447", connect=("tcp/127.0.0.1:7447",))


def test_connect_is_repeatable_on_the_command_line() -> None:
    import tyro

    argv = ["--connect", "tcp/127.0.0.1:7001", "--connect", "tcp/127.0.0.1:7002"]
    assert tyro.cli(RouterArgs, args=argv).connect == ("tcp/127.0.0.1:7001", "tcp/127.0.0.1:7002")
    assert tyro.cli(UpConfig, args=argv).connect == ("tcp/127.0.0.1:7001", "tcp/127.0.0.1:7002")
