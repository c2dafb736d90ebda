"""Helpers of the service tests. A real distributed stack on 127.0.0.1 for the service tests: router, learner, gate,
two sim workers, two simulated stations, each its own process (started with fork+exec,
never a fork of a process holding a session), plus a test-side Zenoh client.
Every wait is bounded."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
from waiting import WAIT, wait_until  # noqa: F401 - re-exported for the service tests

from hiril.router import start_router
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import Keys
from hiril.transport.messages import ActionCmd, Metrics
from hiril.transport.session import Node
from hiril.up import procs

RUN = "svc"
TAU = 0.00503  # about the median DU(s, a_RL) of the seed-0 initial networks: takeovers come and go


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Watcher:
    """Test-side subscriptions (a thread drains them; callbacks only queue)."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.metrics: dict[str, list[Metrics]] = {}
        self.cmds: list[tuple[float, str, ActionCmd]] = []
        self._lock = threading.Lock()
        self._mq = node.subscribe(node.keys.metrics_all, capacity=8192)
        self._cq = node.subscribe(f"{node.keys.root}/sim/*/cmd", capacity=65536)
        self._mdec, self._cdec = Decoder(Metrics), Decoder(ActionCmd)
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            time.sleep(0.01)
            for it in self._mq.drain():
                m = self._mdec.decode(it.payload)
                if not isinstance(m, Rejected):
                    with self._lock:
                        self.metrics.setdefault(m.sender, []).append(m)
            for it in self._cq.drain():
                c = self._cdec.decode(it.payload)
                if not isinstance(c, Rejected):
                    with self._lock:
                        self.cmds.append((it.t_recv, self.node.keys.chunk(it.key, 1), c))

    def latest(self, sender: str) -> dict[str, float]:
        with self._lock:
            ms = self.metrics.get(sender, [])
            return dict(ms[-1].values) if ms else {}

    def history(self, sender: str) -> list[Metrics]:
        with self._lock:
            return list(self.metrics.get(sender, []))

    def commands(self) -> list[tuple[float, str, ActionCmd]]:
        """(receipt time.monotonic(), worker, command) of every ActionCmd seen."""
        with self._lock:
            return list(self.cmds)

    def close(self) -> None:
        self._stop.set()
        self._t.join(5)


class Stack:
    """router + learner + gate + ``sims`` workers + ``stations`` expert stations + a test client.

    ``mode``: the services' Zenoh session mode (client: all through the router; peer: they also
    link to each other directly). ``inference``: the workers' --inference (gate: the gate computes
    a_RL and DU every step; local: each worker does, asking the gate only about takeovers; None:
    hiril.sim's default, SimConfig.inference)."""

    def __init__(self, run_dir: Path, sims: int = 2, stations: int = 2, tau: float = TAU,
                 time_limit_s: float = 6.0, learner_args: tuple[str, ...] = (), mode: str = "client",
                 common_args: tuple[str, ...] = (), inference: str | None = None) -> None:
        self.time_limit_s, self.inference, self.tau = time_limit_s, inference, tau
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.run_dir = run_dir
        self.router = start_router(self.endpoint, timeout_s=30)
        self.procs: dict[str, procs.ServiceProcess] = {}
        self.mode = mode  # the services' --zenoh-mode (the test's own node stays a client)
        self.common = ["--zenoh", self.endpoint, "--zenoh-mode", mode, "--run", RUN, "--metrics-every-s", "0.1",
                       "--log-level", "WARNING", *common_args]
        self.learner_args = ["--run-dir", str(run_dir), "--learning-starts", "32", "--publish-every", "20",
                             "--eval-every", "0",
                             "--checkpoint-every-s", "5", *learner_args]
        try:  # a start that fails stops what was started: no service outlives the test
            self.start("learner", "hiril.learner", self.learner_args)
            self.start("gate", "hiril.gate", ["--threshold", "fixed", "--tau-risk", str(tau), "--max-wait-s", "0.3"])
            for i in range(sims):
                self.start_sim(f"sim-{i}")
            for j in range(stations):
                self.start(f"op-{j}", "hiril.operator", ["--station-id", f"op-{j}", "--model", "expert",
                                                         "--seed", str(j)])
            self.node = Node.connect(self.endpoint, Keys(RUN), "station", "intruder")
            self.watch = Watcher(self.node)
        except BaseException:
            for p in self.procs.values():
                p.stop()
            self.router.stop()
            raise

    def start(self, name: str, module: str, args: list[str]) -> procs.ServiceProcess:
        p = procs.start(module, self.common + args, timeout_s=120, log_path=self.run_dir.parent / f"{name}.log")
        self.procs[name] = p
        return p

    def start_sim(self, wid: str) -> procs.ServiceProcess:
        return self.start(wid, "hiril.sim", ["--worker-id", wid, "--scenario", "0", "--seed", wid[-1],
                                             "--time-limit-s", str(self.time_limit_s), *self.inference_args()])

    def inference_args(self) -> list[str]:
        """The workers' --inference flag, none for hiril.sim's default."""
        return ["--inference", self.inference] if self.inference else []

    def log_tails(self, lines: int = 40) -> dict[str, str]:
        """The last ``lines`` lines of each service's log (for failure reports)."""
        out = {}
        for name in self.procs:
            path = self.run_dir.parent / f"{name}.log"
            if path.exists():
                out[name] = "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
        return out

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> dict[str, int]:
        self.watch.close()
        self.node.close()
        codes = {name: p.stop() for name, p in reversed(list(self.procs.items()))}
        self.router.stop()
        return codes


def decode_log(path: Path) -> list[Any]:
    from hiril.transport.messages import TransitionMessage
    from hiril.transport.translog import read_records

    dec = msgspec.msgpack.Decoder(TransitionMessage)
    return [dec.decode(p) for _, p in read_records(path)]
