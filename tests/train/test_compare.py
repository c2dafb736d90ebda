"""The paper-style comparison driver end to end with a tiny budget (real trainings and evaluations)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_compare_trains_evaluates_and_summarises(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "hiril.experiments.compare", "--out", str(out), "--algos", "hiril", "td3",
         "--seeds", "0", "1", "--episodes", "2", "--eval-scenarios", "1", "--eval-episodes", "1",
         "--runs-root", str(tmp_path / "runs"),
         "--extra=--max-steps 60 --learning-starts 32 --eval-every 1 --eval-episodes 1"],
        capture_output=True, text=True, timeout=880)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert set(s["algos"]) == {"hiril", "td3"}
    for algo in ("hiril", "td3"):
        assert set(s["algos"][algo]["eval"]) == {"1"}
        mean, std = s["algos"][algo]["train"]["collision_rate"]
        assert 0.0 <= mean <= 1.0 and std >= 0.0
    assert s["algos"]["td3"]["train"]["step_intervention_rate"] == [0.0, 0.0]
    assert (out / "training.png").stat().st_size > 1000 and (out / "eval_success.png").stat().st_size > 1000
    assert "| hiril |" in (out / "summary.md").read_text()
    # 4 trainings, then the final policy and checkpoints/best.pt of each run evaluated
    assert len((out / "commands.txt").read_text().splitlines()) == 12
    for algo in ("hiril", "td3"):
        assert set(s["algos"][algo]["eval_best"]) == {"1"} and len(s["algos"][algo]["best_episode"]) == 2
    assert (out / "validation.png").stat().st_size > 1000
