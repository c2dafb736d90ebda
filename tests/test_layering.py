"""Architecture rule: the algorithm code never imports zenoh or libsumo (ARCHITECTURE.md §2)."""

from __future__ import annotations

import subprocess
import sys

import pytest

ALGORITHM_MODULES = [
    "hiril.nets",
    "hiril.risk",
    "hiril.replay",
    "hiril.agents",
    "hiril.intervention",
]


@pytest.mark.parametrize("module", ALGORITHM_MODULES)
def test_algorithm_module_imports_neither_zenoh_nor_libsumo(module: str) -> None:
    code = (
        "import importlib, pkgutil, sys\n"
        f"m = importlib.import_module({module!r})\n"
        "if hasattr(m, '__path__'):\n"
        "    for info in pkgutil.walk_packages(m.__path__, m.__name__ + '.'):\n"
        "        importlib.import_module(info.name)\n"
        "bad = sorted(n for n in sys.modules if n.split('.')[0] in ('zenoh', 'libsumo', 'traci'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"{module} pulled in {out.stdout.strip()}"
