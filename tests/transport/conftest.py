"""Fixtures for transport tests: a free loopback port and a real router subprocess."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from hiril.router import RouterProcess, start_router


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture()
def free_endpoint() -> str:
    """A tcp/127.0.0.1:PORT endpoint nothing listens on (yet)."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    """A real `python -m hiril.router` on 127.0.0.1, one per test module."""
    r = start_router(f"tcp/127.0.0.1:{free_port()}", timeout_s=30.0)
    try:
        yield r
    finally:
        r.stop()
