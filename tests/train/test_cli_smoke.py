"""Each algorithm through the real CLI (`python -m hiril.train`, `python -m hiril.evaluate`) with a tiny budget."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ALGOS = ["hiril", "td3", "iarl", "hula"]


def _run(args: list[str], timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("algo", ALGOS)
def test_train_cli_runs_updates_and_writes_run_directory(algo: str, tmp_path: Path) -> None:
    run = tmp_path / algo
    out = _run(["-m", "hiril.train", "--algo", algo, "--episodes", "2", "--max-steps", "160",
                "--learning-starts", "64", "--checkpoint-every", "1", "--run-dir", str(run), "--no-progress",
                "--threshold", "fixed", "--tau-risk", "0.0", "--eval-every", "1", "--eval-episodes", "1"])
    assert out.returncode == 0, out.stderr[-3000:]
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["algo"] == algo and cfg["episodes"] == 2
    episodes = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    assert 1 <= len(episodes) <= 2
    steps = sum(e["steps"] for e in episodes)
    assert steps == 160 or (len(episodes) == 2 and steps < 160), "--max-steps 160 or the 2 episodes' end"
    stats = [json.loads(x) for x in (run / "train_stats.jsonl").read_text().splitlines()]
    assert stats and stats[-1]["train/n_updates"] > 0
    assert (run / "checkpoints" / "last.pt").exists()
    assert (run / "plots" / "training.png").stat().st_size > 1000
    # Periodic greedy evaluation on validation seeds: a row per episode, best.pt, a plot.
    evals = [json.loads(x) for x in (run / "eval.jsonl").read_text().splitlines()]
    assert [e["episode"] for e in evals] == [e["episode"] + 1 for e in episodes]
    assert all(0.0 <= e["success_rate"] <= 1.0 and e["episodes"] == 1 for e in evals)
    assert (run / "checkpoints" / "best.pt").exists() and (run / "plots" / "eval.png").stat().st_size > 1000
    if algo == "hiril" or algo == "hula":
        # tau_risk 0: any positive risk hands control to the expert.
        assert any(e["human_steps"] > 0 for e in episodes), episodes
    if algo == "td3":
        assert all(e["human_steps"] == 0 for e in episodes)

    ev = _run(["-m", "hiril.evaluate", "--run", str(run), "--scenarios", "1", "--episodes", "1", "--no-progress"])
    assert ev.returncode == 0, ev.stderr[-3000:]
    result = json.loads((run / "eval.json").read_text())
    assert set(result["scenarios"]) == {"1"}
    assert 0.0 <= result["scenarios"]["1"]["success_rate"] <= 1.0
    assert "| 1 |" in ev.stdout


def test_train_cli_rejects_bad_values_with_a_message(tmp_path: Path) -> None:
    out = _run(["-m", "hiril.train", "--r-p", "2.0", "--run-dir", str(tmp_path / "x"), "--no-progress"])
    assert out.returncode != 0
    assert "r_p" in out.stderr and "penalty" in out.stderr
    out = _run(["-m", "hiril.train", "--tau-risk", "0", "--run-dir", str(tmp_path / "y"), "--no-progress"])
    assert out.returncode != 0 and "tau_risk must be > 0" in out.stderr  # the budget rule adapts log(tau)
    out = _run(["-m", "hiril.train", "--budget-end", "1.5", "--run-dir", str(tmp_path / "z"), "--no-progress"])
    assert out.returncode != 0 and "budget_end" in out.stderr


def test_evaluate_names_the_missing_run(tmp_path: Path) -> None:
    out = _run(["-m", "hiril.evaluate", "--run", str(tmp_path / "nope"), "--no-progress"])
    assert out.returncode != 0
    assert "config.json" in out.stderr and "nope" in out.stderr
