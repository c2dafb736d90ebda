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
         "--seeds", "0", "1", "--episodes", "2", "--eval-scenarios", "0,1", "--eval-episodes", "1",
         "--control-noise", "0.05",
         "--runs-root", str(tmp_path / "runs"),
         "--extra=--max-steps 60 --learning-starts 32 --eval-every 1 --eval-episodes 1"],
        capture_output=True, text=True, timeout=880)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert set(s["algos"]) == {"hiril", "td3"}
    for algo in ("hiril", "td3"):
        assert set(s["algos"][algo]["eval"]) == {"0", "1"}
        assert set(s["algos"][algo]["eval_noise"]["0.05"]) == {"1", "mean"}  # S0 is the training scenario
        mean, std = s["algos"][algo]["train"]["collision_rate"]
        assert 0.0 <= mean <= 1.0 and std >= 0.0
    assert s["algos"]["td3"]["train"]["step_intervention_rate"] == [0.0, 0.0]
    assert (out / "training.png").stat().st_size > 1000 and (out / "eval_success.png").stat().st_size > 1000
    assert "| hiril |" in (out / "summary.md").read_text()
    # 4 trainings, then the final policy and checkpoints/best.pt of each run evaluated, then the final
    # policy under control noise
    assert len((out / "commands.txt").read_text().splitlines()) == 16
    assert "control noise 0.05" in (out / "summary.md").read_text()
    for algo in ("hiril", "td3"):
        assert set(s["algos"][algo]["eval_best"]) == {"0", "1"} and len(s["algos"][algo]["best_episode"]) == 2
    assert (out / "validation.png").stat().st_size > 1000
    # Run again (a cut-off batch started anew): nothing finished is trained or evaluated again.
    stamp = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*/eval*.json")}
    again = subprocess.run(proc.args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "4 of 4 trainings already done" in again.stdout
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp
    assert json.loads((out / "summary.json").read_text())["algos"] == s["algos"]


def _write_noise_eval(run: Path, std: float, success: dict[str, float]) -> None:
    run.mkdir(parents=True, exist_ok=True)
    scen = {k: {"success_rate": v, "collision_rate": 1 - v, "mean_distance_m": 100 * v} for k, v in success.items()}
    (run / f"eval_noise{std:g}.json").write_text(json.dumps({"control_noise": std, "scenarios": scen}))


def test_control_noise_table_averages_scenarios_per_seed_then_over_seeds(tmp_path: Path) -> None:
    from hiril.experiments.compare import CompareConfig, _noise_evals

    _write_noise_eval(tmp_path / "hiril__0", 0.05, {"1": 1.0, "2": 0.5})  # seed mean 0.75
    _write_noise_eval(tmp_path / "hiril__1", 0.05, {"1": 0.5, "2": 0.0})  # seed mean 0.25
    _write_noise_eval(tmp_path / "hiril__1", 0.1, {"1": 0.0, "2": 0.0})   # one seed only: no row
    c = CompareConfig(out=tmp_path / "out", algos=("hiril",), seeds=(0, 1), runs_root=tmp_path)
    rows = _noise_evals(c, "hiril")
    assert set(rows) == {"0.05"}
    assert rows["0.05"]["mean"]["success_rate"] == pytest.approx((0.5, 0.25))  # mean, std of [0.75, 0.25]
    assert rows["0.05"]["1"]["success_rate"] == pytest.approx((0.75, 0.25))
    assert rows["0.05"]["mean"]["mean_distance_m"] == pytest.approx((50.0, 25.0))


def test_control_noise_needs_an_unseen_scenario(tmp_path: Path) -> None:
    from hiril.experiments.compare import CompareConfig

    with pytest.raises(ValueError, match="other than the training scenario"):
        CompareConfig(out=tmp_path, control_noise=0.05, eval_scenarios="0")
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        CompareConfig(out=tmp_path, control_noise=1.5)


def test_distributed_runtime_trains_each_run_with_hiril_up(tmp_path: Path) -> None:
    import tyro

    from hiril.experiments.compare import Arm, CompareConfig, _train_cmd
    from hiril.up.stack import UpConfig

    c = CompareConfig(out=tmp_path / "out", runtime="distributed", parallel=1, episodes=40, workers=3, stations=1,
                      operator="novice", runs_root=tmp_path / "runs", extra="--tau-risk 0.2")
    cmd = _train_cmd(c, Arm("hiril", "hiril"), 1)
    assert cmd[1:3] == ["-m", "hiril.up"]
    up = tyro.cli(UpConfig, args=cmd[3:])
    assert (up.seed, up.episodes, up.workers, up.operators, up.model) == (1, 40, 3, 1, ("novice",))
    assert up.run_dir == tmp_path / "runs" / "hiril__1" and up.intervention.tau_risk == 0.2
    with pytest.raises(ValueError, match="--runtime distributed needs"):
        CompareConfig(out=tmp_path, runtime="distributed", operator="none")


def test_arms_name_their_runs_and_carry_their_own_operator_and_arguments(tmp_path: Path) -> None:
    import tyro

    from hiril.experiments.compare import Arm, CompareConfig, _train_cmd
    from hiril.train.config import TrainConfig

    c = CompareConfig(out=tmp_path, arms=("hiril=hiril", "random=hiril --takeover-score random", "nov=hula@novice"),
                      runs_root=tmp_path / "runs", extra="--tau-risk 0.2")
    arms = c.arm_list()
    assert [a.name for a in arms] == ["hiril", "random", "nov"]
    cfgs = [tyro.cli(TrainConfig, args=_train_cmd(c, a, 3)[3:]) for a in arms]
    assert [x.intervention.takeover_score for x in cfgs] == ["du", "random", "du"]
    assert [(x.algo, x.operator) for x in cfgs] == [("hiril", "expert"), ("hiril", "expert"), ("hula", "novice")]
    assert cfgs[1].run_dir == tmp_path / "runs" / "random__3" and {x.intervention.tau_risk for x in cfgs} == {0.2}
    assert Arm.parse("a=td3") == Arm("a", "td3")
    (tmp_path / "runs" / "random__3" / "checkpoints").mkdir(parents=True)  # a run cut off after a checkpoint:
    (tmp_path / "runs" / "random__3" / "checkpoints" / "last.pt").write_bytes(b"")
    assert "--resume" in _train_cmd(c, arms[1], 3)  # trained on from there, while commands.txt lists
    made = tyro.cli(TrainConfig, args=_train_cmd(c, arms[1], 3, fresh=True)[3:])  # the command that made it
    assert made.resume is None and made.run_dir == cfgs[1].run_dir and made.intervention.takeover_score == "random"
    for bad in ("hiril", "a=ppo", "a__b=hiril", "=hiril"):
        with pytest.raises(ValueError, match="NAME=ALGO"):
            Arm.parse(bad)
    with pytest.raises(ValueError, match="must differ"):
        CompareConfig(out=tmp_path, arms=("a=hiril", "a=td3"))


def test_a_failed_job_stops_the_batch_only_after_the_running_ones_finish(tmp_path: Path) -> None:
    """A batch whose job fails must not leave the others training behind it (a batch run again would
    then start a second process on the same run directory): no new job starts, the running ones end
    and are marked done, and the error names the failed job and its log."""
    from hiril.experiments.compare import _run_all

    ok = tmp_path / "ok.txt"
    cmds = [[sys.executable, "-c", "import sys; sys.exit(3)"],
            [sys.executable, "-c", f"import time, pathlib; time.sleep(2.5); pathlib.Path({str(ok)!r}).write_text('x')"],
            [sys.executable, "-c", f"import pathlib; pathlib.Path({str(tmp_path / 'never.txt')!r}).write_text('x')"]]
    done = [tmp_path / f"done{i}" for i in range(3)]
    with pytest.raises(RuntimeError, match=r"1 job\(s\) failed, 1 not started: \(3\) .*train-bad\.log"):
        _run_all(cmds, 2, tmp_path, "train", done, ["bad", "slow", "third"])
    assert ok.exists() and done[1].exists()  # the running job finished and was marked
    assert not done[0].exists() and not (tmp_path / "never.txt").exists() and not done[2].exists()
    assert (tmp_path / "train-bad.log").read_text().startswith("# ")  # each log names its command


def test_a_run_cut_before_its_first_checkpoint_is_set_aside_and_trained_anew(tmp_path: Path) -> None:
    from hiril.experiments.compare import Arm, CompareConfig, _set_aside_if_cut_before_checkpoint, _train_cmd

    c = CompareConfig(out=tmp_path / "out", runs_root=tmp_path / "runs")
    run = tmp_path / "runs" / "hiril__0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "best.pt").write_bytes(b"b")  # a periodic evaluation's best, no last.pt yet
    (run / "episodes.jsonl").write_text("{}\n")
    aside = _set_aside_if_cut_before_checkpoint(c, "hiril__0")
    assert aside == tmp_path / "runs" / "hiril__0.cut-1" and (aside / "episodes.jsonl").exists() and not run.exists()
    assert "--resume" not in _train_cmd(c, Arm("hiril", "hiril"), 0)
    (run / "checkpoints").mkdir(parents=True)  # cut again: the next name, nothing overwritten
    (run / "x").write_text("")
    assert _set_aside_if_cut_before_checkpoint(c, "hiril__0") == tmp_path / "runs" / "hiril__0.cut-2"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"")  # resumable: left where it is
    assert _set_aside_if_cut_before_checkpoint(c, "hiril__0") is None and run.exists()
    assert _set_aside_if_cut_before_checkpoint(c, "td3__0") is None  # no directory at all
