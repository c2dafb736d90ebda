"""Shared pytest set-up: keep torch to few threads (the CI machine has 2 shared cores)."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


def pytest_sessionstart(session) -> None:
    """Compile the intention's numba loop (hiril.gate.compiled) once, before any test starts a gate
    process: in a fresh checkout that takes seconds, and the processes then load it from numba's cache."""
    from hiril.gate import compiled

    compiled.warm_up()
