"""Bounded polling for the tests that start real processes (tests/conftest.py puts this folder on sys.path)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

WAIT = 60.0


def wait_until(cond: Callable[[], Any], timeout: float = WAIT, what: str = "condition", poll_s: float = 0.05) -> Any:
    """cond()'s first truthy value, polled every ``poll_s``; AssertionError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
