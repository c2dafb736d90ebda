"""``python -m hiril.up`` runs the whole stack as local processes and stops it cleanly."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from stack_helpers import free_port

pytestmark = pytest.mark.timeout(300)


def test_up_runs_the_stack_for_the_given_time_and_reports_episodes(tmp_path: Path) -> None:
    run_dir = tmp_path / "up"
    p = subprocess.run(
        [sys.executable, "-m", "hiril.up", "--workers", "2", "--operators", "1", "--seconds", "8",
         "--listen", f"tcp/127.0.0.1:{free_port()}", "--run", "uptest", "--run-dir", str(run_dir),
         "--tau-risk", "0.00503", "--learning-starts", "16", "--time-limit-s", "3", "--log-level", "WARNING"],
        capture_output=True, text=True, timeout=280)
    assert p.returncode == 0, p.stdout + p.stderr
    summary = json.loads(next(x for x in p.stdout.splitlines() if x.startswith("hiril.up summary "))[17:])
    assert summary["episodes"] >= 2
    assert 0.0 <= summary["step_intervention_rate"] <= 1.0
    logs = sorted(x.name for x in (run_dir / "logs").iterdir())
    assert logs == ["gate.log", "learner.log", "op-0.log", "sim-0.log", "sim-1.log"]
    for name in logs:
        assert " READY " in (run_dir / "logs" / name).read_text(), name
    workers = {json.loads(x)["worker"] for x in (run_dir / "episodes.jsonl").read_text().splitlines()}
    assert workers == {"sim-0", "sim-1"}
    assert (run_dir / "checkpoints" / "last.pt").exists() and (run_dir / "transitions.log").stat().st_size > 8
