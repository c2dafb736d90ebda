"""Start services as child processes (``python -m hiril.<name> ...``) and wait for READY.

Children are new interpreters (``subprocess``: fork + exec, never a forked copy of a
process holding a Zenoh session). Used by ``hiril.up``, the service tests and bench/.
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
from collections.abc import Sequence
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)


class ServiceProcess:
    """One ``python -m <module> <args>`` child; stdout lines are kept (and teed to ``log_path``)."""

    def __init__(self, module: str, args: Sequence[str], log_path: Path | None = None,
                 env: dict[str, str] | None = None) -> None:
        self.module, self.args = module, list(args)
        self.name = module.rsplit(".", 1)[-1]
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self._log: IO[str] | None = open(log_path, "a", encoding="utf-8") if log_path else None  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, "-m", module, *self.args], stdout=subprocess.PIPE,
                                     stderr=self._log if self._log else None, text=True, env=full_env)
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True, name=f"pump-{self.name}").start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            if self._log:
                self._log.write(line + "\n")
                self._log.flush()
            self._q.put(line)
        self._q.put(None)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def wait_line(self, marker: str, timeout_s: float) -> str:
        """First stdout line containing ``marker``; RuntimeError on exit or timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"{self.module} {' '.join(self.args)}: no {marker!r} line within {timeout_s} s")
            try:
                line = self._q.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if line is None:
                raise RuntimeError(f"{self.module} exited with {self.proc.wait()} before printing {marker!r}")
            if marker in line:
                return line

    def wait_ready(self, timeout_s: float) -> str:
        return self.wait_line(" READY", timeout_s)

    def kill(self) -> None:
        """SIGKILL (a crash, for fault tests)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, wait up to ``timeout_s``, then SIGKILL; the exit code."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                return self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("%s did not exit on SIGTERM within %.0f s: killing", self.module, timeout_s)
                self.proc.kill()
        rc = self.proc.wait(timeout=timeout_s)
        if self._log:
            self._log.close()
            self._log = None
        return rc


def start(module: str, args: Sequence[str], timeout_s: float = 60.0, log_path: Path | None = None,
          env: dict[str, str] | None = None) -> ServiceProcess:
    """Start a service and wait for its READY line (stops it again on failure)."""
    p = ServiceProcess(module, args, log_path, env)
    try:
        p.wait_ready(timeout_s)
    except BaseException:
        p.stop()
        raise
    return p
