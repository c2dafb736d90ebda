"""CLI plumbing shared by every service: common config fields, ids, READY line, signals.

Every service prints exactly one line ``hiril.<role> READY <id> <endpoint>`` to stdout
once its Zenoh session is open and its entities are declared, and exits 0 on SIGTERM
or SIGINT (after undeclaring everything and closing the session).
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import os
import re
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, TypeVar

from hiril.transport.keys import Keys, check_id
from hiril.transport.messages import Metrics
from hiril.transport.session import Node, check_endpoint, session_config

log = logging.getLogger(__name__)

T = TypeVar("T")

READY = "READY"


@dataclass(frozen=True)
class ServiceConfig:
    """Fields every service has."""

    zenoh: str = "tcp/127.0.0.1:7447"
    """Router endpoint to connect to, PROTO/HOST:PORT (start one with python -m hiril.router)."""
    run: str = "default"
    """Run name: the <run> chunk of every key; all processes of one run use the same value."""
    zenoh_mode: str = "client"
    """client: every sample goes through the router (works from anywhere the router is reachable);
    peer: also listen (--zenoh-listen) so the run's other peers link to this process directly and
    skip the router hop (fastest on one machine or one LAN; every peer must reach the others)."""
    zenoh_listen: str = ""
    """Peer mode only: where to listen, PROTO/HOST:PORT (port 0 = any); default an OS-chosen port on
    127.0.0.1 when the router is on loopback, else on 0.0.0.0."""
    connect_timeout_s: float = 30.0
    """Give up when no router answers within this many seconds."""
    metrics_every_s: float = 1.0
    """Publish this process's Metrics this often (s)."""
    router_lost_warn_s: float = 5.0
    """Say so (a WARNING in the log; zenoh/router_lost_s in the metrics) once no Zenoh router has been
    reachable for this long (s). The process keeps its state meanwhile; zenoh reconnects by itself
    when a router listens on the endpoint again (docs/distributed.md, fault table)."""
    log_level: str = "INFO"
    """Python logging level (DEBUG, INFO, WARNING, ...)."""

    def __post_init__(self) -> None:
        check_endpoint(self.zenoh)
        session_config(self.zenoh, self.zenoh_mode, self.zenoh_listen)  # a bad --zenoh-mode / -listen fails here
        Keys(self.run)
        if self.connect_timeout_s <= 0 or self.metrics_every_s <= 0 or self.router_lost_warn_s <= 0:
            raise ValueError("connect_timeout_s, metrics_every_s and router_lost_warn_s must be > 0 (seconds)")
        if not isinstance(logging.getLevelName(self.log_level.upper()), int):
            raise ValueError(f"log_level {self.log_level!r} is not a logging level; use DEBUG, INFO, WARNING or ERROR")


def check_spin_us(spin_us: float) -> None:
    """ValueError unless ``spin_us`` (--spin-us of gate, sim and up) is a finite value >= 0."""
    if not 0 <= spin_us < float("inf"):
        raise ValueError(f"--spin-us must be >= 0 (microseconds; 0 = sleep while waiting), got {spin_us}")


def cli_flags(obj: Any, names: tuple[str, ...] | None = None) -> list[str]:
    """The command-line flags that give a child process ``obj``'s values: one flag per field whose
    value differs from its default (the child has the same library defaults, so nothing else needs
    saying). Nested dataclasses are walked without a prefix (they are nested with
    ``tyro.conf.OmitArgPrefixes``), except ``replay`` (``--replay.capacity``). ``names``: only these
    top-level fields."""
    out: list[str] = []
    for f in dataclasses.fields(obj):
        if names is not None and f.name not in names:
            continue
        v = getattr(obj, f.name)
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        if dataclasses.is_dataclass(v):
            sub = cli_flags(v)
            out += [f"--{f.name}.{x[2:]}" if f.name == "replay" else x for x in sub]
            continue
        if v == default:
            continue
        flag = "--" + f.name.replace("_", "-")
        if isinstance(v, bool):
            out.append(flag if v else "--no-" + f.name.replace("_", "-"))
        elif v is None:
            out += [flag, "None"]
        elif isinstance(v, (tuple, list)):
            out += [flag, *(str(x) for x in v)]
        else:
            out += [flag, str(v.value if isinstance(v, enum.Enum) else v)]
    return out


def connect(cfg: ServiceConfig, role: str, ident: str) -> Node:
    """The service's node: ``cfg.zenoh`` in ``cfg.zenoh_mode``, waiting up to ``cfg.connect_timeout_s``."""
    return Node.connect(cfg.zenoh, Keys(cfg.run), role, ident, cfg.connect_timeout_s, cfg.zenoh_mode,
                        cfg.zenoh_listen)


def parse_cli(cls: type[T], argv: list[str] | None, description: str | None) -> T:
    """``tyro.cli`` that turns a config's ValueError/TypeError into one line on stderr and exit 2."""
    import tyro

    try:
        return tyro.cli(cls, args=argv, description=description)
    except (ValueError, TypeError) as exc:
        print(f"{cls.__module__}: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def default_id(prefix: str) -> str:
    """``<prefix>-<hostname>-<pid>``, cut and cleaned to a valid key chunk (unique per process)."""
    host = re.sub(r"[^A-Za-z0-9_.\-]", "-", socket.gethostname())[:32] or "host"
    return check_id(f"{prefix}-{host}-{os.getpid()}"[:64], f"{prefix} id")


def setup_logging(level: str) -> None:
    logging.basicConfig(level=level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")


def stop_on_signals() -> threading.Event:
    """An event set by SIGTERM / SIGINT (install from the main thread)."""
    stop = threading.Event()

    def _on_signal(signum: int, _frame: object) -> None:
        log.info("received %s, shutting down", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    return stop


def announce_ready(role: str, ident: str, endpoint: str) -> None:
    """Print the one READY line on stdout (what hiril.up, tests and compose healthchecks wait for)."""
    log.info("%s %s connected to %s", role, ident, endpoint)
    print(f"hiril.{role} {READY} {ident} {endpoint}", flush=True)


class RouterLink:
    """Whether this process's session reaches a Zenoh router, watched from a daemon thread.

    Polls ``session.info.routers_zid()`` every ``poll_s``. When it has been empty for
    ``lost_warn_s`` the log gets one WARNING (and one more when a router is back, with the
    outage's length); :meth:`values` gives the metrics ``zenoh/router_connected`` (0/1),
    ``zenoh/router_lost_s`` (the current outage, 0 when connected) and ``zenoh/router_outages``
    (outages seen). Nothing here reconnects: zenoh does that by itself, and the service keeps its
    state while it waits."""

    def __init__(self, node: Node, lost_warn_s: float, poll_s: float = 0.25) -> None:
        if lost_warn_s <= 0 or poll_s <= 0:
            raise ValueError(f"lost_warn_s and poll_s must be > 0, got {lost_warn_s}, {poll_s}")
        self.node, self.lost_warn_s, self.poll_s = node, lost_warn_s, poll_s
        self.outages = 0
        self._lost_since: float | None = None
        self._warned = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="router-link", daemon=True)
        self._thread.start()
        node.on_close(self.close)  # joined before the session closes: never cut off inside a zenoh call

    def _connected(self) -> bool | None:
        """Whether a router is reachable; None once the node is closed (a closed session reports no
        routers rather than failing, so the node's own flag ends the watch)."""
        if self.node.closed:
            return None
        try:
            return bool(list(self.node.session.info.routers_zid()))
        except Exception:  # the session closed under us: the process is shutting down
            return None

    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            up = self._connected()
            if up is None:
                return
            self.check(up, time.monotonic())

    def check(self, up: bool, now: float) -> None:
        """One observation: ``up`` = a router is reachable at monotonic time ``now``."""
        if not up:
            if self._lost_since is None:
                self._lost_since, self._warned = now, False
                self.outages += 1
                log.info("%s %s: the Zenoh router at %s is gone; waiting for it", self.node.role,
                         self.node.ident, self.node.endpoint)
            elif not self._warned and now - self._lost_since >= self.lost_warn_s:
                self._warned = True
                log.warning("%s %s: no Zenoh router at %s for %.1f s; keeping state, zenoh reconnects when one "
                            "listens there again", self.node.role, self.node.ident, self.node.endpoint,
                            now - self._lost_since)
        elif self._lost_since is not None:
            (log.warning if self._warned else log.info)(
                "%s %s: Zenoh router back after %.1f s", self.node.role, self.node.ident, now - self._lost_since)
            self._lost_since = None

    def values(self) -> dict[str, float]:
        since = self._lost_since
        lost = 0.0 if since is None else time.monotonic() - since
        return {"zenoh/router_connected": float(since is None), "zenoh/router_lost_s": lost,
                "zenoh/router_outages": float(self.outages)}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2 * self.poll_s + 1)


class MetricsTicker:
    """Publishes ``Metrics`` on ``metrics/<role>/<id>`` at most every ``period_s``, with the
    :class:`RouterLink` figures of the process's session added to every set."""

    def __init__(self, node: Node, period_s: float, router_lost_warn_s: float = ServiceConfig.router_lost_warn_s
                 ) -> None:
        self.node, self.period_s = node, period_s
        self._next = time.monotonic() + period_s
        self.key = node.keys.metrics(node.role, node.ident)
        self.link = RouterLink(node, router_lost_warn_s)

    def due(self) -> bool:
        return time.monotonic() >= self._next

    def publish(self, values: dict[str, float], step: int = 0) -> None:
        self._next = time.monotonic() + self.period_s
        self.node.publish(self.key, Metrics(sender=self.node.ident, role=self.node.role,
                                            values={**{k: float(v) for k, v in values.items()},
                                                    **self.link.values()},
                                            step=int(step), t_ns=time.time_ns()), block=False)
