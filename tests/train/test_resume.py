"""--resume continues a run exactly: stop after 2 episodes + resume to 4 == 4 episodes straight."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

COMMON = ["--algo", "hiril", "--seed", "5", "--time-limit-s", "5", "--learning-starts", "48",
          "--tau-risk", "0.05", "--no-progress", "--threads", "1", "--eval-every", "1", "--eval-episodes", "1"]


def _train(*args: str) -> None:
    out = subprocess.run([sys.executable, "-m", "hiril.train", *COMMON, *args], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]


def _episodes(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_resume_continues_identically(tmp_path: Path) -> None:
    straight, split = tmp_path / "straight", tmp_path / "split"
    _train("--episodes", "4", "--run-dir", str(straight))
    _train("--episodes", "2", "--run-dir", str(split))
    assert len(_episodes(split)) == 2
    _train("--episodes", "4", "--resume", str(split))
    a, b = _episodes(straight), _episodes(split)
    assert [e["episode"] for e in b] == [0, 1, 2, 3]
    assert a == b, "a resumed run must reproduce the uninterrupted one episode for episode"
    # The budget threshold's state and the best checkpoint's score are resumed too.
    ev = lambda run: (run / "eval.jsonl").read_text()  # noqa: E731
    assert ev(straight) == ev(split)
    stats = lambda run: [json.loads(x)["risk/tau"] for x in (run / "train_stats.jsonl").read_text().splitlines()]  # noqa: E731
    assert stats(straight) == stats(split)
    out = subprocess.run([sys.executable, "-m", "hiril.train", *COMMON, "--tau-risk", "0.5", "--episodes", "5",
                          "--resume", str(split)], capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "tau_risk" in out.stderr, "a changed option must be refused on resume"


def test_resume_without_checkpoint_says_what_is_missing(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    out = subprocess.run([sys.executable, "-m", "hiril.train", "--resume", str(tmp_path / "empty"), "--no-progress"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "run directory" in out.stderr


def test_resume_keeps_the_runs_agent_settings_when_library_defaults_changed(tmp_path: Path) -> None:
    import torch

    run = tmp_path / "old"
    # A run made when kl_weight 1e-2 was the default: its config.json says null (= the default
    # of the day), its checkpoint holds the value that was used.
    _train("--episodes", "1", "--kl-weight", "0.01", "--run-dir", str(run))
    cfg = json.loads((run / "config.json").read_text())
    cfg["kl_weight"] = None
    (run / "config.json").write_text(json.dumps(cfg))
    out = subprocess.run([sys.executable, "-m", "hiril.train", *COMMON, "--episodes", "2", "--resume", str(run)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "biqn.kl_weight: run 0.01" in out.stderr  # says what differs, and that the run keeps its own
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert state["agent"]["config"]["biqn"]["kl_weight"] == 0.01 and state["episode"] == 2


def test_resume_takes_the_runs_own_options_and_refuses_a_changed_one(tmp_path: Path) -> None:
    import torch

    run = tmp_path / "lam20"
    _train("--episodes", "1", "--bc-weight", "20", "--run-dir", str(run))  # not today's default (100)
    saved = (run / "config.json").read_text()
    # Only --resume and what may change: every other option is the run's own, not today's default.
    out = subprocess.run([sys.executable, "-m", "hiril.train", "--resume", str(run), "--episodes", "2",
                          "--no-progress"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert state["episode"] == 2 and state["agent"]["config"]["bc_weight"] == 20.0
    assert state["agent"]["config"]["seed"] == 5
    assert (run / "config.json").read_text() == saved
    out = subprocess.run([sys.executable, "-m", "hiril.train", "--resume", str(run), "--episodes", "3",
                          "--bc-weight", "30", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "bc_weight (run: 20.0, now: 30.0)" in out.stderr
