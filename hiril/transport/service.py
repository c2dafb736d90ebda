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
    log_level: str = "INFO"
    """Python logging level (DEBUG, INFO, WARNING, ...)."""

    def __post_init__(self) -> None:
        check_endpoint(self.zenoh)
        session_config(self.zenoh, self.zenoh_mode, self.zenoh_listen)  # a bad --zenoh-mode / -listen fails here
        Keys(self.run)
        if self.connect_timeout_s <= 0 or self.metrics_every_s <= 0:
            raise ValueError("connect_timeout_s and metrics_every_s must be > 0 (seconds)")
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


class MetricsTicker:
    """Publishes ``Metrics`` on ``metrics/<role>/<id>`` at most every ``period_s``."""

    def __init__(self, node: Node, period_s: float) -> None:
        self.node, self.period_s = node, period_s
        self._next = time.monotonic() + period_s
        self.key = node.keys.metrics(node.role, node.ident)

    def due(self) -> bool:
        return time.monotonic() >= self._next

    def publish(self, values: dict[str, float], step: int = 0) -> None:
        self._next = time.monotonic() + self.period_s
        self.node.publish(self.key, Metrics(sender=self.node.ident, role=self.node.role,
                                            values={k: float(v) for k, v in values.items()},
                                            step=int(step), t_ns=time.time_ns()), block=False)
