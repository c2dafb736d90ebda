"""Zenoh sessions, liveliness and non-blocking subscriptions.

- :func:`client_config` / :func:`peer_config` / :func:`router_config`: configs from a
  ``tcp/HOST:PORT`` endpoint. client = every sample goes through the router; peer = connect
  to the router too, but also listen, so that the run's other peers (told by the router's
  gossip) connect straight to this process and samples between two peers skip the router
  (one process hop less each way on the sim -> gate -> sim loop; bench/transport.py);
  router = listen. Multicast scouting is off: processes find each other only through the
  router they are given.
- :func:`open_client`: open a session (client or peer), retrying until the router answers
  (bounded by a timeout).
- :class:`Node`: one process's session plus everything it declared; :meth:`Node.close`
  undeclares all of it (reverse order) before closing the session.
- :class:`QueueSubscriber`: the subscriber callback only copies the payload into a
  bounded deque and notifies; it never blocks and never calls zenoh. Consumers
  ``get(timeout, spin_s)`` / ``drain()`` on their own thread.

Processes that hold a session must be started with the ``spawn`` start method.
"""

from __future__ import annotations

import json
import logging
import os
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from hiril.transport.codec import encode
from hiril.transport.keys import Keys
from hiril.transport.messages import Message

log = logging.getLogger(__name__)

_ENDPOINT_RE = re.compile(r"^(tcp|tls|udp|quic|ws)/(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9_.\-]+):([0-9]{1,5})$")


def check_endpoint(endpoint: str) -> str:
    """Return ``endpoint`` if it looks like ``tcp/HOST:PORT`` (or tls/udp/quic/ws), else ValueError."""
    if not isinstance(endpoint, str):
        raise TypeError(f"endpoint must be a str like 'tcp/127.0.0.1:7447', got {type(endpoint).__name__}")
    m = _ENDPOINT_RE.match(endpoint)
    if not m or not 0 < int(m.group(3)) < 65536:
        raise ValueError(
            f"endpoint {endpoint!r} is not PROTO/HOST:PORT; use e.g. 'tcp/127.0.0.1:7447' "
            "(PROTO one of tcp, tls, udp, quic, ws; PORT 1-65535)"
        )
    return endpoint


CONFIG_ENV = "HIRIL_ZENOH_CONFIG"

SECURE_PROTOS = ("tls", "quic")
"""Listen protocols that carry TLS; with $HIRIL_ZENOH_CONFIG (certificates, users, ACL) they may face a network."""


def endpoint_host(endpoint: str) -> str:
    """The HOST of ``PROTO/HOST:PORT`` (brackets of an IPv6 address kept)."""
    return check_endpoint(endpoint).split("/", 1)[1].rsplit(":", 1)[0]


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an endpoint's HOST) is this machine only: 127.0.0.0/8, ::1 or localhost."""
    return host in ("localhost", "[::1]", "::1") or host.startswith("127.")


def check_exposure(listen: str, insecure: bool = False, exposed_on: str = "") -> str:
    """Refuse a router listen that other machines can reach without TLS and credentials.

    Anyone who reaches a plain router can declare a station and drive a car, publish worker
    commands or read the run, so a non-loopback ``listen`` needs a TLS protocol (tls/quic) with
    $HIRIL_ZENOH_CONFIG naming the certificates, users and ACL (services/compose.secure.yaml), or
    ``insecure`` (the user's explicit choice, e.g. a private network). ``exposed_on``: the host
    address the port is reachable on from outside when that differs from the listen address (a
    Docker bridge's published port); the check uses it instead. Returns ``listen``; ValueError
    with what to do otherwise."""
    host = endpoint_host(listen)
    reach = exposed_on or host
    if insecure or is_loopback(reach):
        return listen
    proto = listen.split("/", 1)[0]
    if proto in SECURE_PROTOS and os.environ.get(CONFIG_ENV):
        return listen
    why = (f"${CONFIG_ENV} is not set" if proto in SECURE_PROTOS else f"{proto}/ carries no TLS")
    raise ValueError(
        f"refusing to listen on {listen}" + (f" (reachable on {exposed_on})" if exposed_on else "")
        + f" without TLS and credentials ({why}): anyone who reaches it can join the run as a station and "
        "drive a car. Listen on 127.0.0.1, or use TLS + users + ACL (a tls/ endpoint with $HIRIL_ZENOH_CONFIG; "
        "services/compose.secure.yaml, docs/deployment.md), or pass --insecure (HIRIL_INSECURE=1 in compose) "
        "to accept an open router on a network you trust")


def _base_config(mode: str) -> zenoh.Config:
    """Zenoh config to start from: the JSON5 file named by $HIRIL_ZENOH_CONFIG (TLS, user/password,
    ACL: services/zenoh/, docs/deployment.md) or zenoh's defaults; mode and no multicast scouting on top."""
    path = os.environ.get(CONFIG_ENV)
    if path:
        if not os.path.isfile(path):
            raise FileNotFoundError(f"${CONFIG_ENV}={path!r} does not name a file; unset it or point it at a "
                                    "zenoh JSON5 config (see services/zenoh/ and docs/deployment.md)")
        cfg = zenoh.Config.from_file(path)
    else:
        cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


MODES = ("client", "peer")
"""Session modes a service may use (--zenoh-mode)."""


def client_config(endpoint: str) -> zenoh.Config:
    """Client-mode config that connects to the router at ``endpoint``."""
    cfg = _base_config("client")
    cfg.insert_json5("connect/endpoints", json.dumps([check_endpoint(endpoint)]))
    return cfg


def default_peer_listen(endpoint: str) -> str:
    """Where a peer listens when not told: an OS-chosen port on loopback when the router is on
    loopback (one machine: nothing is exposed), else on every interface (other machines' peers
    must reach it)."""
    return f"tcp/{'127.0.0.1' if is_loopback(endpoint_host(endpoint)) else '0.0.0.0'}:0"


def peer_config(endpoint: str, listen: str = "") -> zenoh.Config:
    """Peer-mode config: connect to the router at ``endpoint`` and listen on ``listen`` (default
    :func:`default_peer_listen`; port 0 = any free port) for direct links from the other peers.

    With $HIRIL_ZENOH_CONFIG (TLS, passwords, ACL) a peer would accept links outside the
    router's access control, so ``listen`` must then be given (e.g. a ``tls/...`` endpoint
    with the listen certificate in that file)."""
    if os.environ.get(CONFIG_ENV) and not listen:
        raise ValueError(f"peer mode with ${CONFIG_ENV} needs an explicit --zenoh-listen (a peer listens for "
                         "direct links, which the router's TLS/ACL does not guard); use --zenoh-mode client, "
                         "or give e.g. --zenoh-listen tls/HOST:0 with a listen certificate in the config file")
    cfg = _base_config("peer")
    cfg.insert_json5("connect/endpoints", json.dumps([check_endpoint(endpoint)]))
    cfg.insert_json5("listen/endpoints", json.dumps([_check_listen(listen or default_peer_listen(endpoint))]))
    return cfg


def _check_listen(endpoint: str) -> str:
    m = _ENDPOINT_RE.match(endpoint) if isinstance(endpoint, str) else None
    if not m or not 0 <= int(m.group(3)) < 65536:  # port 0: the OS picks one
        raise ValueError(f"listen endpoint {endpoint!r} is not PROTO/HOST:PORT; use e.g. 'tcp/0.0.0.0:0' "
                         "(port 0 = any free port)")
    return endpoint


def session_config(endpoint: str, mode: str = "client", listen: str = "") -> zenoh.Config:
    """The config of a service session in ``mode`` (see :data:`MODES`)."""
    if mode == "client":
        if listen:
            raise ValueError("--zenoh-listen is for --zenoh-mode peer; a client does not listen")
        return client_config(endpoint)
    if mode == "peer":
        return peer_config(endpoint, listen)
    raise ValueError(f"--zenoh-mode must be one of {', '.join(MODES)}, got {mode!r}")


def router_config(listen: list[str] | str, connect: list[str] | tuple[str, ...] = ()) -> zenoh.Config:
    """Router-mode config listening on ``listen`` (one endpoint or several) and linked to the
    routers at ``connect`` (router-to-router links: one router per site, the sites' routers linked,
    docs/capacity.md). Zenoh opens those links in the background and keeps trying while the other
    router is down or gone, so the routers may start in any order."""
    endpoints = [listen] if isinstance(listen, str) else list(listen)
    if not endpoints:
        raise ValueError("router_config needs at least one listen endpoint, e.g. 'tcp/127.0.0.1:7447'")
    if isinstance(connect, str):
        raise TypeError("router_config's connect is a list of endpoints, e.g. ['tcp/10.0.0.2:7447']")
    cfg = _base_config("router")
    cfg.insert_json5("listen/endpoints", json.dumps([check_endpoint(e) for e in endpoints]))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps([check_endpoint(e) for e in connect]))
    return cfg


def open_client(endpoint: str, timeout_s: float = 10.0, retry_s: float = 0.1, mode: str = "client",
                listen: str = "") -> zenoh.Session:
    """Open a session (``mode`` client or peer) to the router at ``endpoint``, retrying for up to ``timeout_s``.

    Raises ConnectionError naming the endpoint when no router answered in time."""
    cfg_endpoint = check_endpoint(endpoint)
    if timeout_s <= 0 or retry_s <= 0:
        raise ValueError("timeout_s and retry_s must be > 0")
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while True:
        try:  # a bad mode / listen raises ValueError on the first pass, not after the timeout
            session = zenoh.open(session_config(cfg_endpoint, mode, listen))
            if mode == "peer" and not _router_reached(session, deadline):
                session.close()  # a peer opens without any router: wait for one, as a client does
                raise zenoh.ZError(f"no router at {endpoint}")
            return session
        except zenoh.ZError as exc:
            last = exc
        if time.monotonic() + retry_s > deadline:
            raise ConnectionError(
                f"no Zenoh router answered at {endpoint} within {timeout_s:.1f} s; start one with "
                f"`python -m hiril.router --listen {endpoint}` or fix --zenoh ({last})"
            )
        time.sleep(retry_s)


def _router_reached(session: zenoh.Session, deadline: float) -> bool:
    """Whether the peer ``session`` got its link to the router (waits a little, up to ``deadline``)."""
    until = min(deadline, time.monotonic() + 1.0)
    while True:
        if list(session.info.routers_zid()):
            return True
        if time.monotonic() >= until:
            return False
        time.sleep(0.01)


@dataclass(frozen=True)
class Received:
    """One sample taken off a subscription."""

    key: str
    payload: bytes
    kind: str
    """"put" or "delete" (liveliness: token appeared / disappeared)."""
    t_recv: float
    """time.monotonic() when the callback ran."""


class QueueSubscriber:
    """Bounded queue fed by a zenoh subscriber callback (drops the oldest when full).

    The callback does only a bytes copy, a deque append and a notify. ``dropped``
    counts samples lost to the bound."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._q: deque[Received] = deque(maxlen=capacity)
        self._cond = threading.Condition()
        self.dropped = 0
        self.received = 0

    def _callback(self, sample: zenoh.Sample) -> None:
        item = Received(
            str(sample.key_expr),
            sample.payload.to_bytes(),
            "delete" if sample.kind == zenoh.SampleKind.DELETE else "put",
            time.monotonic(),
        )
        with self._cond:
            if len(self._q) == self._q.maxlen:
                self.dropped += 1
            self._q.append(item)
            self.received += 1
            self._cond.notify_all()

    def get(self, timeout: float | None = None, spin_s: float = 0.0) -> Received | None:
        """Oldest queued sample; waits up to ``timeout`` s (None: forever); None on timeout.

        ``spin_s`` > 0: poll for the first ``spin_s`` of the wait (at most ``timeout``) instead
        of sleeping, releasing the GIL between polls so the subscriber callback can run. Work
        done right after a sleep runs 2-3x slower than in a hot loop (docs/benchmarks.md), so a
        lockstep loop that expects its answer
        within a millisecond or two goes on sooner by spinning, at the price of a core while it
        waits (bench/transport.py)."""
        if spin_s < 0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s}")
        if spin_s > 0 and not self._q:
            t0 = time.perf_counter()
            end = t0 + (spin_s if timeout is None else min(spin_s, timeout))
            while not self._q and time.perf_counter() < end:
                time.sleep(0)  # releases the GIL: the zenoh thread's callback may append meanwhile
            if timeout is not None:
                timeout = max(0.0, timeout - (time.perf_counter() - t0))
        with self._cond:
            if not self._q and not self._cond.wait_for(lambda: bool(self._q), timeout=timeout):
                return None
            return self._q.popleft()

    def drain(self) -> list[Received]:
        """Every queued sample, oldest first, without waiting."""
        with self._cond:
            items = list(self._q)
            self._q.clear()
            return items

    def __len__(self) -> int:
        with self._cond:
            return len(self._q)


class Node:
    """A process's Zenoh session and the entities it declared (context manager).

    Args:
        session: an open session (e.g. from :func:`open_client`); the node owns it.
        keys: the run's key expressions.
        role, ident: this process's role and id (``sender`` of its messages).
        endpoint: the router endpoint the session connects to (for logs).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, role: str, ident: str, endpoint: str = "") -> None:
        self.session = session
        self.endpoint = endpoint or "its endpoint"
        self.keys = keys
        self.role = role
        self.ident = ident
        keys.alive(role, ident)  # validates role and id
        self._declared: list[Any] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._token: Any = None  # the liveliness token, once announced
        self._closed = False
        self._on_close: list[Callable[[], None]] = []

    @classmethod
    def connect(cls, endpoint: str, keys: Keys, role: str, ident: str, timeout_s: float = 10.0,
                mode: str = "client", listen: str = "") -> Node:
        """Open a session (``mode`` client or peer, see :func:`session_config`) to ``endpoint`` and wrap it."""
        keys.alive(role, ident)
        return cls(open_client(endpoint, timeout_s, mode=mode, listen=listen), keys, role, ident, endpoint)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has begun."""
        return self._closed

    def _track(self, entity: Any) -> Any:
        self._declared.append(entity)
        return entity

    def announce(self) -> zenoh.LivelinessToken:
        """Declare this process's liveliness token ``alive/<role>/<id>``."""
        self._token = self._track(self.session.liveliness().declare_token(self.keys.alive(self.role, self.ident)))
        return self._token

    def withdraw(self) -> None:
        """Undeclare the liveliness token (others see this process leave) but keep the session, so
        what is already on its way can still be taken. Idempotent; close() does it anyway."""
        token = self._token
        if token is None or self._closed:
            return
        self._token = None
        self._declared.remove(token)
        try:
            token.undeclare()
        except zenoh.ZError as exc:
            log.debug("undeclaring the liveliness token failed: %s", exc)

    def subscribe(self, key_expr: str, capacity: int = 1024, into: QueueSubscriber | None = None) -> QueueSubscriber:
        """Subscribe ``key_expr`` into a bounded queue (``into``: an existing one, so that samples of
        several keys from one publisher stay in the order they were put)."""
        q = into if into is not None else QueueSubscriber(capacity)
        self._track(self.session.declare_subscriber(key_expr, q._callback))
        return q

    def watch_alive(self, role: str | None = None, capacity: int = 1024) -> QueueSubscriber:
        """Liveliness changes of ``role`` (all roles when None), present tokens first (history)."""
        q = QueueSubscriber(capacity)
        sub = self.session.liveliness().declare_subscriber(self.keys.alive_all(role), q._callback, history=True)
        self._track(sub)
        return q

    def publish(self, key_expr: str, msg: Message | bytes, *, express: bool = True, block: bool = True) -> None:
        """Encode (when a Message) and put on ``key_expr`` via a publisher cached per key.

        ``express``: send at once, no batching. ``block``: when a transmit queue is full,
        wait instead of dropping. Keep it True for traffic that must arrive (StepObs,
        ActionCmd, Transition, lease notices: a lost one stalls a lockstep worker or
        loses data); pass False for periodic newest-wins traffic (OperatorInput,
        StationStatus, Roster, Metrics). Both are fixed by the first publish on a key."""
        pub = self._publishers.get(key_expr)
        if pub is None:
            cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
            pub = self._track(self.session.declare_publisher(key_expr, express=express, congestion_control=cc))
            self._publishers[key_expr] = pub
        pub.put(encode(msg) if isinstance(msg, Message) else msg)

    def serve(self, key_expr: str, capacity: int = 16) -> zenoh.Queryable:
        """Declare a queryable whose queries queue in a bounded ring (nothing runs in a callback).

        Poll it from your own thread: ``q = queryable.try_recv()``; when not None,
        ``with q: q.reply(q.key_expr, payload)``."""
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        return self._track(self.session.declare_queryable(key_expr, zenoh.handlers.RingChannel(capacity)))

    def get(self, selector: str, timeout_s: float = 5.0) -> list[bytes]:
        """Payloads of every successful reply to a query on ``selector``, waiting at most ``timeout_s``."""
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        out = []
        for reply in self.session.get(selector, timeout=timeout_s):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def on_close(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` at the start of :meth:`close`, before anything is undeclared: the place for a
        helper thread that calls into the session to stop and be joined. A thread still inside a
        zenoh call when the interpreter exits is cut off mid-call, and the process aborts ("FATAL:
        exception not rethrown", exit -6) instead of exiting 0."""
        self._on_close.append(fn)

    def close(self) -> None:
        """Stop the helpers registered with :meth:`on_close` (newest first), undeclare everything (newest
        first), then close the session. Idempotent."""
        if self._closed:
            return
        for fn in reversed(self._on_close):
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - closing goes on whatever one helper does
                log.warning("a close hook failed: %r", exc)
        self._on_close.clear()
        self._closed = True
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except zenoh.ZError as exc:  # the session may already be half down
                log.debug("undeclare failed during close: %s", exc)
        self._declared.clear()
        self._publishers.clear()
        self.session.close()

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

