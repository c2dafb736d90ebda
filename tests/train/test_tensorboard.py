"""hiril.train writes TensorBoard event files beside its JSONL (RUN_DIR/tb/), read back with
TensorBoard's own EventAccumulator: the tags, one rollout/ event per episode, the JSONL's values
at the env-step count, a resumed run appending to the same folder, and --no-tensorboard."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from hiril.train.tensorboard import TensorBoardError, TensorBoardLog

TINY = ["--algo", "hiril", "--seed", "3", "--time-limit-s", "4", "--learning-starts", "32", "--threads", "1",
        "--no-progress", "--eval-every", "1", "--eval-episodes", "1"]


def _train(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hiril.train", *args], capture_output=True, text=True, timeout=300)


def _rows(run: Path, name: str) -> list[dict]:
    return [json.loads(x) for x in (run / name).read_text().splitlines()]


def _events(run: Path) -> EventAccumulator:
    acc = EventAccumulator(str(run / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return acc


def _check_against_jsonl(run: Path) -> EventAccumulator:
    acc = _events(run)
    tags = set(acc.Tags()["scalars"])
    for tag in ("rollout/reward", "rollout/reward_shaped", "rollout/distance_m", "rollout/collision",
                "rollout/success", "rollout/steps", "human/step_rate", "human/takeovers", "human/intervened",
                "train/critic_loss", "train/n_updates", "risk/tau", "replay/size", "eval/success_rate",
                "eval/mean_reward"):
        assert tag in tags, f"{tag} not in {sorted(tags)}"
    episodes, stats, evals = _rows(run, "episodes.jsonl"), _rows(run, "train_stats.jsonl"), _rows(run, "eval.jsonl")
    reward = acc.Scalars("rollout/reward")
    assert len(reward) == len(episodes)
    # The global step is the env-step count at the episode's end.
    assert [e.step for e in reward] == [sum(r["steps"] for r in episodes[: i + 1]) for i in range(len(episodes))]
    for tag, key in (("rollout/reward", "reward"), ("rollout/reward_shaped", "shaped_reward"),
                     ("rollout/distance_m", "distance_m"), ("rollout/steps", "steps"),
                     ("human/step_rate", "step_intervention_rate"), ("human/takeovers", "takeovers"),
                     ("human/intervened", "intervened")):
        assert [e.value for e in acc.Scalars(tag)] == pytest.approx([float(r[key]) for r in episodes], rel=1e-6), tag
    for tag in ("train/critic_loss", "risk/tau", "replay/size"):
        ev = acc.Scalars(tag)
        assert [e.step for e in ev] == [r["time/env_steps"] for r in stats], tag
        assert [e.value for e in ev] == pytest.approx([r[tag] for r in stats], rel=1e-6), tag
    ev = acc.Scalars("eval/success_rate")
    assert [(e.step, e.value) for e in ev] == [(r["env_steps"], pytest.approx(r["success_rate"])) for r in evals]
    return acc


def test_train_writes_event_files_with_the_jsonl_values_and_a_resume_appends_and_is_recorded(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = _train(*TINY, "--episodes", "2", "--run-dir", str(run))
    assert out.returncode == 0, out.stderr[-3000:]
    assert len(_rows(run, "episodes.jsonl")) == 2 and _rows(run, "train_stats.jsonl")
    assert len(list((run / "tb").glob("events.out.tfevents.*"))) == 1
    _check_against_jsonl(run)

    out = _train(*TINY, "--episodes", "3", "--resume", str(run))
    assert out.returncode == 0, out.stderr[-3000:]
    assert len(list((run / "tb").glob("events.out.tfevents.*"))) == 2  # a new file in the same folder
    acc = _check_against_jsonl(run)
    assert len(acc.Scalars("rollout/reward")) == 3
    # The run directory also says which code made each part of the run (starts.jsonl).
    starts = _rows(run, "starts.jsonl")
    assert [(x["role"], x["episode"]) for x in starts] == [("hiril.train", 0), ("hiril.train", 2)]
    assert starts[1]["env_steps"] > 0 and "--resume" in starts[1]["argv"] and starts[0]["code"] != "unknown"


def test_no_tensorboard_writes_no_event_file(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = _train(*TINY, "--episodes", "1", "--max-steps", "20", "--eval-every", "0", "--run-dir", str(run),
                 "--no-tensorboard")
    assert out.returncode == 0, out.stderr[-3000:]
    assert len(_rows(run, "episodes.jsonl")) == 1
    assert not (run / "tb").exists() and not list(run.rglob("events.out.tfevents.*"))
    assert json.loads((run / "config.json").read_text())["tensorboard"] is False


def test_without_the_tensorboard_package_the_error_names_the_opt_out(tmp_path: Path) -> None:
    run = tmp_path / "run"
    code = ("import sys; sys.modules['tensorboard'] = None  # as if it were not installed\n"
            "from hiril.train.loop import main; main(sys.argv[1:])")
    out = subprocess.run([sys.executable, "-c", code, "--episodes", "1", "--run-dir", str(run), "--no-progress"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-3000:]
    assert "--no-tensorboard" in out.stderr and "pip install" in out.stderr
    assert not run.exists(), "nothing is written before the check"


def test_a_file_where_the_event_folder_goes_and_a_bad_step_are_refused(tmp_path: Path) -> None:
    (tmp_path / "tb").write_text("not a folder")
    with pytest.raises(TensorBoardError, match="--no-tensorboard"):
        TensorBoardLog(tmp_path / "tb")
    tb = TensorBoardLog(tmp_path / "ok")
    try:
        with pytest.raises(ValueError, match="env-step count"):
            tb.write("episodes.jsonl", {}, step=-1)
        assert tb.write("config.json", {"x/y": 1.0}, step=0) == {}  # a file with no scalars writes none
        assert tb.write("train_stats.jsonl", {"train/a": 1.5, "episode": 3, "train/none": None}, 7) == {"train/a": 1.5}
    finally:
        tb.close()
