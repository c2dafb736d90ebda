"""Helpers for deployment tests: load the scripts in services/, free loopback ports."""

from __future__ import annotations

import importlib.util
import socket
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[2]
SERVICES = REPO / "services"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def load_script(name: str) -> ModuleType:
    """Import services/<name>.py as a module (services/ is not a package)."""
    spec = importlib.util.spec_from_file_location(f"services_{name}", SERVICES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
