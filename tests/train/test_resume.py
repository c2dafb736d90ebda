"""--resume continues a run exactly: stopped (or killed) and resumed == the same episodes straight."""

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


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_resume_continues_identically_even_after_a_kill_past_its_checkpoint(tmp_path: Path) -> None:
    """Stopped after 2 episodes, resumed to 3, then killed (as it were) with its last checkpoint still at
    episode 2: the second resume drops what episode 2 logged (episodes, evaluation, stats), takes it again,
    and the run's files read as the uninterrupted 4-episode run's, episode for episode; the budget
    threshold (risk/tau in the stats) and the best checkpoint's score resume too. A changed option is
    refused."""
    import shutil

    straight, killed = tmp_path / "straight", tmp_path / "killed"
    _train("--episodes", "4", "--run-dir", str(straight))
    _train("--episodes", "2", "--run-dir", str(killed))
    shutil.copy(killed / "checkpoints" / "last.pt", tmp_path / "at2.pt")
    _train("--episodes", "3", "--resume", str(killed))  # logs episode 2, then "dies" before a checkpoint:
    shutil.copy(tmp_path / "at2.pt", killed / "checkpoints" / "last.pt")  # its last checkpoint is episode 2's
    assert [e["episode"] for e in _episodes(killed)] == [0, 1, 2]
    _train("--episodes", "4", "--resume", str(killed))
    assert _episodes(killed) == _episodes(straight)  # no episode twice, each as the uninterrupted run had it
    def rows(run: Path, name: str) -> list[dict]:
        return [{k: v for k, v in json.loads(x).items() if k != "t"}  # "t": wall clock
                for x in (run / name).read_text().splitlines()]

    for name in ("eval.jsonl", "train_stats.jsonl"):
        assert rows(killed, name) == rows(straight, name), name
    out = subprocess.run([sys.executable, "-m", "hiril.train", *COMMON, "--tau-risk", "0.5", "--episodes", "5",
                          "--resume", str(killed)], capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "tau_risk" in out.stderr, "a changed option must be refused on resume"


def test_rundir_reads_one_row_per_episode_and_cuts_back_after_a_checkpoint(tmp_path: Path) -> None:
    from hiril.train.rundir import RunDir

    rd = RunDir(tmp_path)
    for e, v in [(0, "a"), (1, "a"), (2, "old"), (1, "b"), (2, "new"), (3, "b")]:  # a run resumed at 1 once
        rd.append("episodes.jsonl", {"episode": e, "v": v})
    rd.append("eval.jsonl", {"episode": 2, "v": "old"})
    rd.append("eval.jsonl", {"episode": 2, "v": "new"})
    assert [(r["episode"], r["v"]) for r in rd.episodes()] == [(0, "a"), (1, "b"), (2, "new"), (3, "b")]
    assert [r["v"] for r in rd.evals()] == ["new"]
    for e in (1, 2, 3):
        rd.append("train_stats.jsonl", {"episode": e})
    assert rd.cut_back(2) == {"episodes.jsonl": 3, "train_stats.jsonl": 1}  # rows >= 2; stats/evals after 2
    assert [(r["episode"], r["v"]) for r in rd.read("episodes.jsonl")] == [(0, "a"), (1, "a"), (1, "b")]
    assert [r["episode"] for r in rd.read("train_stats.jsonl")] == [1, 2]
    assert rd.cut_back(2) == {}  # nothing more to drop
