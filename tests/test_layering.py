"""Architecture rules (ARCHITECTURE.md §2, docs/architecture.md): the pure layer never imports the
network stack, message codec, web server or SUMO, and every module imports only downward."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PURE_MODULES = [
    "hiril.checks",
    "hiril.nets",
    "hiril.risk",
    "hiril.replay",
    "hiril.agents",
    "hiril.metrics",
    "hiril.operators",
    "hiril.env",
    "hiril.gate.decision",
    "hiril.gate.intervention",
    "hiril.gate.arbitration",
    "hiril.gate.intention",
    "hiril.gate.compiled",
]
"""The method and its world: none may import zenoh, msgspec, aiohttp, nor (outside hiril.env) libsumo."""

LAYERS = [
    ("hiril.checks", "hiril.nets", "hiril.risk", "hiril.replay", "hiril.metrics", "hiril.env", "hiril.operators",
     "hiril.gate.compiled"),
    ("hiril.agents", "hiril.gate.intervention", "hiril.gate.decision", "hiril.gate.arbitration", "hiril.gate.intention",
     "hiril.gate"),
    ("hiril.transport",),
    ("hiril.train", "hiril.gate.book", "hiril.gate.config", "hiril.gate.desk", "hiril.gate.shipper", "hiril.gate.local",
     "hiril.gate.service", "hiril.gate.__main__"),
    ("hiril.learner", "hiril.sim", "hiril.station"),
    ("hiril.up", "hiril.console", "hiril.experiments", "hiril.router", "hiril.demo", "hiril.operator",
     "hiril.evaluate"),
]
"""Layers from the bottom: a module may import its own layer and those below, never one above."""


def _layer(module: str) -> int | None:
    best: tuple[int, int] | None = None  # (prefix length, layer): the longest prefix decides
    for i, names in enumerate(LAYERS):
        for n in names:
            if (module == n or module.startswith(n + ".") and n != "hiril.gate") and (best is None or len(n) > best[0]):
                best = (len(n), i)
    return None if best is None else best[1]


def _modules() -> dict[str, Path]:
    out = {}
    for p in (ROOT / "hiril").rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m == "hiril" or m.startswith("hiril.")}


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_module_imports_no_network_codec_web_or_sumo(module: str) -> None:
    banned = "('zenoh', 'msgspec', 'aiohttp', 'traci')" + ("" if module.startswith("hiril.env") else " + ('libsumo',)")
    code = (
        "import importlib, pkgutil, sys\n"
        f"m = importlib.import_module({module!r})\n"
        "if hasattr(m, '__path__'):\n"
        "    for info in pkgutil.walk_packages(m.__path__, m.__name__ + '.'):\n"
        "        importlib.import_module(info.name)\n"
        f"bad = sorted(n for n in sys.modules if n.split('.')[0] in {banned})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"{module} pulled in {out.stdout.strip()}"


def test_every_module_has_a_layer_and_imports_only_downward() -> None:
    mods = _modules()
    unplaced = sorted(m for m in mods if m != "hiril" and _layer(m) is None)
    assert not unplaced, f"modules without a layer in tests/test_layering.py: {unplaced}"
    upward = []
    for m, path in sorted(mods.items()):
        if m == "hiril":
            continue
        for imp in _imports(path):
            li, lm = _layer(imp), _layer(m)
            if li is not None and lm is not None and li > lm:
                upward.append(f"{m} (layer {lm}) imports {imp} (layer {li})")
    assert not upward, "upward imports:\n" + "\n".join(upward)
