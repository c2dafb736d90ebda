"""Helpers of the console tests: a real stack on 127.0.0.1 (router, learner, gate, one sim
worker, the console server) as separate processes, a test-side Zenoh watcher, and headless
Chromium (Debian's /usr/bin/chromium) driven by playwright. Every wait is bounded."""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from waiting import wait_until as _wait_until

from hiril.router import start_router
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import Keys
from hiril.transport.messages import (
    ActionCmd,
    LeaseNotice,
    LeaseRevoke,
    StepObs,
    Transition,
    TransitionMessage,
)
from hiril.transport.session import Node
from hiril.up import procs

RUN = "console"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--autoplay-policy=no-user-gesture-required"]
WAIT = 60.0


def have_browser() -> bool:
    return os.path.exists(CHROMIUM)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until(cond: Callable[[], Any], timeout: float = WAIT, what: str = "condition") -> Any:
    """tests/waiting.py's wait_until, polling every 20 ms (browser state changes fast)."""
    return _wait_until(cond, timeout, what, poll_s=0.02)


@dataclass(frozen=True)
class Seen:
    t: float
    """time.monotonic() at receipt."""
    msg: Any


class Watcher:
    """Test-side subscriptions: commands, observations, transitions, lease notices (callbacks only queue)."""

    def __init__(self, node: Node) -> None:
        k = node.keys
        self.node = node
        self._subs = {"cmd": (node.subscribe(f"{k.root}/sim/*/cmd", 65536), Decoder(ActionCmd)),
                      "obs": (node.subscribe(k.obs_all, 65536), Decoder(StepObs)),
                      "tr": (node.subscribe(k.transitions_all, 65536), Decoder(TransitionMessage)),
                      "lease": (node.subscribe(f"{k.root}/station/*/lease", 4096), Decoder(LeaseNotice))}
        self.seen: dict[str, list[Seen]] = {name: [] for name in self._subs}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.005):
            for name, (q, dec) in self._subs.items():
                for it in q.drain():
                    m = dec.decode(it.payload)
                    if not isinstance(m, Rejected):
                        with self._lock:
                            self.seen[name].append(Seen(it.t_recv, m))

    def get(self, name: str, since: float = 0.0) -> list[Seen]:
        with self._lock:
            return [s for s in self.seen[name] if s.t >= since]

    def human_cmds(self, station: str, since: float = 0.0) -> list[Seen]:
        return [s for s in self.get("cmd", since) if s.msg.source == "human" and s.msg.station == station]

    def transitions(self, since: float = 0.0) -> list[Transition]:
        return [s.msg for s in self.get("tr", since) if isinstance(s.msg, Transition)]

    def revokes(self, station: str, since: float = 0.0) -> list[Seen]:
        return [s for s in self.get("lease", since) if isinstance(s.msg, LeaseRevoke) and s.msg.station == station]

    def close(self) -> None:
        self._stop.set()
        self._t.join(5)


class ConsoleStack:
    """router + learner (--no-train) + gate (tau_risk 0: every step wants a human) + one sim + the console."""

    def __init__(self, logs: Path, console_args: tuple[str, ...] = ()) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.logs = logs
        self.router = start_router(self.endpoint, timeout_s=30)
        self.procs: dict[str, procs.ServiceProcess] = {}
        common = ["--zenoh", self.endpoint, "--run", RUN, "--log-level", "WARNING", "--metrics-every-s", "0.1"]
        self.common = common
        try:
            self._start("learner", "hiril.learner", ["--run-dir", str(logs / "run"), "--no-train"])
            # A 1 s input-silence revoke (the default is 0.2 s): these tests check what happens and why;
            # on a loaded machine a starved browser misses a 200 ms window and loses its lease
            # (how fast a revoke comes is bench/console.py's business).
            self._start("gate", "hiril.gate", ["--threshold", "fixed", "--tau-risk", "0", "--max-wait-s", "0.3",
                                               "--lease-timeout-s", "1.0"])
            self._start("sim-0", "hiril.sim", ["--worker-id", "sim-0", "--scenario", "0", "--seed", "0",
                                               "--time-limit-s", "60"])
            line = self._start("console", "hiril.console", ["--port", "0", "--console-id", "con",
                                                            *console_args]).lines
            self.url = next(x for x in line if " READY " in x).split()[-1]
            self.node = Node.connect(self.endpoint, Keys(RUN), "station", "watcher")
            self.watch = Watcher(self.node)
        except BaseException:
            self.close()
            raise

    def _start(self, name: str, module: str, args: list[str]) -> procs.ServiceProcess:
        p = procs.start(module, self.common + args, timeout_s=120, log_path=self.logs / f"{name}.log")
        self.procs[name] = p
        return p

    def story(self, since: float) -> str:
        """What a failing wait needs to be diagnosed: the lease notices and human commands seen
        since ``since`` and the tails of the gate's and the console's logs."""
        w = self.watch
        lines = [f"+{s.t - since:.2f}s {s.msg!r}" for s in w.get("lease", since)]
        cmds: dict[str, int] = {}
        for c in w.get("cmd", since):
            cmds[f"{c.msg.source}:{c.msg.station}"] = cmds.get(f"{c.msg.source}:{c.msg.station}", 0) + 1
        lines.append(f"commands since: {cmds}")
        for name in ("gate", "console"):
            f = self.logs / f"{name}.log"
            if f.exists():
                lines += [f"--- {name}.log (tail)"] + f.read_text(errors="replace").splitlines()[-15:]
        return "\n".join(lines)

    def close(self) -> dict[str, int]:
        if hasattr(self, "watch"):
            self.watch.close()
            self.node.close()
        codes = {name: p.stop() for name, p in reversed(list(self.procs.items()))}
        self.router.stop()
        return codes


def login(page: Any, url: str, operator: str, token: str = "") -> str:
    """Open the console, log in as ``operator``; the station id the console assigned."""
    page.goto(url)
    page.fill("#operator", operator)
    if token:
        page.fill("#token", token)
    page.click("#connect")
    page.wait_for_function("window.hiril.station !== ''", timeout=30_000)
    return str(page.evaluate("window.hiril.station"))
