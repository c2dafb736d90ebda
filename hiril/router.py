"""``python -m hiril.router --listen tcp/127.0.0.1:7447``: the run's Zenoh router.

The only process of the stack that other machines must reach; every other process
connects to it (``--zenoh tcp/HOST:7447``), as a client, or as a peer that also links
directly to the run's other peers (``--zenoh-mode peer``). ``zenohd`` can replace it.

A run across sites has one router per site, linked: ``--connect tls/ROUTER-A:7447`` (repeatable)
makes this router open a router-to-router link to each, so a site's clients reach every
other site's processes through their two routers (docs/capacity.md).

Readiness: once listening it logs and prints one line to stdout,
``hiril.router READY <endpoint>``, and flushes. :func:`start_router` starts it as a
subprocess and waits for that line. SIGTERM / SIGINT close the session and exit 0.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Annotated

import tyro
import zenoh

from hiril.transport.session import (
    CONFIG_ENV,
    SECURE_PROTOS,
    check_endpoint,
    check_exposure,
    endpoint_host,
    is_loopback,
    router_config,
)

log = logging.getLogger("hiril.router")

READY_PREFIX = "hiril.router READY "


def check_link(connect: str, insecure: bool = False, listen: tuple[str, ...] = ()) -> str:
    """Refuse a router-to-router link (``--connect``) that is not an endpoint, that names one of this
    router's own ``listen`` endpoints, or that leaves this machine in clear: a link to another
    machine carries the whole run (stations' inputs included), so it needs a TLS protocol (tls/quic)
    with $HIRIL_ZENOH_CONFIG (certificates, credentials) or ``insecure``. Returns ``connect``;
    ValueError saying what to change otherwise."""
    try:
        check_endpoint(connect)
    except ValueError as exc:
        raise ValueError(f"--connect: {exc}") from None
    if connect in listen:
        raise ValueError(f"--connect {connect} is this router's own --listen; name the other site's router")
    proto = connect.split("/", 1)[0]
    if insecure or is_loopback(endpoint_host(connect)) or (proto in SECURE_PROTOS and os.environ.get(CONFIG_ENV)):
        return connect
    why = f"${CONFIG_ENV} is not set" if proto in SECURE_PROTOS else f"{proto}/ carries no TLS"
    raise ValueError(
        f"refusing to link to the router at {connect} without TLS ({why}): the link carries the whole run "
        f"across the network. Use a tls/ endpoint with ${CONFIG_ENV} naming the certificates "
        "(docs/deployment.md), or pass --insecure on a network you trust")


@dataclass(frozen=True)
class RouterArgs:
    """Run a Zenoh router for a HiRIL run."""

    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    """Endpoint(s) to listen on, PROTO/HOST:PORT. Other machines need a reachable address (tls/0.0.0.0:7447
    with $HIRIL_ZENOH_CONFIG, or --insecure for plain tcp)."""
    log_level: str = "INFO"
    """Python logging level."""
    insecure: bool = False
    """Allow a listen other machines can reach with no TLS and credentials (anyone who reaches it can join the
    run as a station), and a --connect to another machine in clear. Without it both are refused: use TLS +
    users + ACL (docs/deployment.md)."""
    exposed_on: str = ""
    """The host address the port is reachable on from outside when that differs from the listen address
    (a Docker bridge's published port, e.g. 127.0.0.1); the exposure check uses it."""
    connect: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """Another router to link to, PROTO/HOST:PORT; repeat it for several (one router per site, the sites' routers
    linked: docs/capacity.md). Tried in the background and again while one is down, so the routers may
    start in any order. One on another machine needs TLS (tls/ with $HIRIL_ZENOH_CONFIG) or --insecure.
    Replaces connect/endpoints of the $HIRIL_ZENOH_CONFIG file when given."""

    def __post_init__(self) -> None:
        if not self.listen:
            raise ValueError("--listen needs at least one endpoint, e.g. tcp/127.0.0.1:7447")
        for e in self.listen:
            check_exposure(check_endpoint(e), self.insecure, self.exposed_on)
        for e in self.connect:
            check_link(e, self.insecure, self.listen)


def serve(args: RouterArgs, stop: threading.Event) -> int:
    """Run the router until ``stop`` is set; 0 on clean shutdown, 2 when it cannot listen."""
    try:
        session = zenoh.open(router_config(list(args.listen), list(args.connect)))
    except zenoh.ZError as exc:
        log.error("cannot listen on %s: %s (is the port already in use?)", ", ".join(args.listen), exc)
        return 2
    try:
        log.info("Zenoh router %s listening on %s%s", session.zid(), ", ".join(args.listen),
                 f", linking to {', '.join(args.connect)}" if args.connect else "")
        print(READY_PREFIX + " ".join(args.listen), flush=True)
        while not stop.wait(0.5):
            pass
        log.info("shutting down")
    finally:
        session.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = tyro.cli(RouterArgs, args=argv)
    except ValueError as exc:
        print(f"hiril.router: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    stop = threading.Event()

    def _on_signal(signum: int, _frame: object) -> None:
        log.info("received %s", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    return serve(args, stop)


class RouterProcess:
    """A ``python -m hiril.router`` subprocess (for tests, benchmarks and hiril.up)."""

    def __init__(self, listen: str, proc: subprocess.Popen[str]) -> None:
        self.endpoint = listen
        self.proc = proc
        self._lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.put(line.rstrip("\n"))
        self._lines.put(None)

    def wait_ready(self, timeout_s: float) -> None:
        """Wait for the READY line; RuntimeError if the router exits or timeout_s passes first."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"router on {self.endpoint} not ready within {timeout_s} s")
            try:
                line = self._lines.get(timeout=left)
            except queue.Empty:
                continue
            if line is None:
                raise RuntimeError(f"router on {self.endpoint} exited with {self.proc.wait()} before it was ready")
            if line.startswith(READY_PREFIX):
                return

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, wait up to timeout_s, then SIGKILL; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                return self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        return self.proc.wait(timeout=timeout_s)

    def __enter__(self) -> RouterProcess:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def start_router(listen: str, timeout_s: float = 20.0, connect: tuple[str, ...] = ()) -> RouterProcess:
    """Start ``python -m hiril.router --listen listen [--connect C ...]`` and wait until it is ready
    (ready = listening; the links to ``connect`` come up in the background)."""
    check_endpoint(listen)
    for c in connect:
        check_link(c, listen=(listen,))
    extra = [a for c in connect for a in ("--connect", c)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hiril.router", "--listen", listen, *extra, "--log-level", "WARNING"],
        stdout=subprocess.PIPE, stderr=None, text=True,
    )
    router = RouterProcess(listen, proc)
    try:
        router.wait_ready(timeout_s)
    except BaseException:
        router.stop()
        raise
    return router


if __name__ == "__main__":
    sys.exit(main())
