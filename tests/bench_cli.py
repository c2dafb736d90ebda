"""Runs a bench/ script as a user does and returns its final JSON line (tests/conftest.py puts this
folder on sys.path)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def run_bench(script: str, *args: str, timeout: float, out: Path | None = None) -> dict[str, Any]:
    """``python bench/<script> ARGS [--out OUT]`` from the repository root: exit status 0, and the
    last line printed is one JSON object, the same one written to ``out`` when given."""
    cmd = [sys.executable, f"bench/{script}", *args, *(["--out", str(out)] if out is not None else [])]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    last = json.loads(proc.stdout.strip().splitlines()[-1])
    if out is not None:
        assert last == json.loads(out.read_text()), f"{out} holds another JSON than the final line printed"
    return last


def assert_cores_add_up(cores: dict[str, float]) -> None:
    """A bench's "cores busy" figures: sims and gate busy, the total at least their sum. Each figure
    is rounded to 3 decimals on its own, so the sum may miss by up to 1.5e-3."""
    assert cores["sims"] > 0 and cores["gate"] > 0, cores
    assert cores["total"] >= cores["sims"] + cores["gate"] - 1.5e-3, cores
