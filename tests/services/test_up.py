"""``python -m hiril.up`` runs the whole stack as local processes and stops it cleanly."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from stack_helpers import decode_log, free_port

from hiril.transport.messages import Transition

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
    rows = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == summary["episodes"]  # the summary counts the episodes the learner wrote
    # Both workers drove: their steps reached the learner. (Not "both finished an episode": on a loaded
    # machine a worker that waits for the one station at each takeover may not finish one in 8 s.)
    stepped = {m.worker for m in decode_log(run_dir / "transitions.log") if isinstance(m, Transition)}
    assert stepped == {"sim-0", "sim-1"} and {r["worker"] for r in rows} <= stepped
    assert (run_dir / "checkpoints" / "last.pt").exists()


def test_up_stops_after_the_episodes_with_hiril_trains_run_directory(tmp_path: Path) -> None:
    """--episodes N: the learner stops after N finished episodes of all workers, writes hiril.train's
    layout (config.json with hiril.train's fields, last.pt, best.pt, eval.jsonl, plots), and
    hiril.evaluate reads the run as it reads an embedded one."""
    run_dir = tmp_path / "up"
    p = subprocess.run(
        [sys.executable, "-m", "hiril.up", "--workers", "2", "--operators", "1", "--episodes", "4",
         "--listen", f"tcp/127.0.0.1:{free_port()}", "--run", "upeps", "--run-dir", str(run_dir),
         "--learning-starts", "16", "--time-limit-s", "3", "--eval-every", "2", "--eval-episodes", "1",
         "--log-level", "WARNING"],
        capture_output=True, text=True, timeout=280)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    summary = json.loads((run_dir / "up_summary.json").read_text())
    assert summary["finished"] and summary["episodes"] == 4 and summary["train/updates"] > 0
    assert 0.0 < summary["learner/utd"] <= 1.0 + 1e-9
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["runtime"] == "distributed" and cfg["episodes"] == 4 and cfg["intervention"]["threshold"] == "budget"
    assert len((run_dir / "episodes.jsonl").read_text().splitlines()) == 4
    assert [json.loads(x)["episode"] for x in (run_dir / "eval.jsonl").read_text().splitlines()][:2] == [2, 4]
    for f in ("checkpoints/last.pt", "checkpoints/best.pt", "plots/training.png", "plots/eval.png"):
        assert (run_dir / f).exists(), f
    # The learner's TensorBoard event files (tb/), at the received-transition (env-step) count.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    episodes = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    reward = acc.Scalars("rollout/reward")
    assert [e.value for e in reward] == pytest.approx([r["reward"] for r in episodes], rel=1e-6)
    assert [e.step for e in reward] == sorted(e.step for e in reward) and reward[-1].step <= summary["learner/received"]
    stats = [json.loads(x) for x in (run_dir / "train_stats.jsonl").read_text().splitlines()]
    assert [e.step for e in acc.Scalars("train/critic_loss")] == [r["learner/received"] for r in stats]
    assert [e.step for e in acc.Scalars("eval/success_rate")] == [json.loads(x)["env_steps"] for x in
                                                                   (run_dir / "eval.jsonl").read_text().splitlines()]
    assert {"human/step_rate", "replay/size", "learner/utd"} <= set(acc.Tags()["scalars"])
    ev = subprocess.run([sys.executable, "-m", "hiril.evaluate", "--run", str(run_dir), "--scenarios", "1",
                         "--episodes", "1", "--no-progress"], capture_output=True, text=True, timeout=120)
    assert ev.returncode == 0, ev.stderr[-2000:]
    assert json.loads((run_dir / "eval.json").read_text())["scenarios"]["1"]["episodes"] == 1
    # The gate kept its takeover threshold in the run's gate/ (its --hold-dir), where a restarted gate
    # and hiril.evaluate --operator find the tau the run reached.
    from hiril.gate.intervention import load_threshold

    kept = load_threshold(run_dir / "gate" / "threshold-upeps.json")
    assert kept is not None and kept["steps"] >= sum(e["steps"] for e in episodes)
    ev = subprocess.run([sys.executable, "-m", "hiril.evaluate", "--run", str(run_dir), "--scenarios", "1",
                         "--episodes", "1", "--operator", "expert", "--no-progress"],
                        capture_output=True, text=True, timeout=120)
    assert ev.returncode == 0, ev.stderr[-2000:]
    oncall = json.loads((run_dir / "eval_operator-expert.json").read_text())
    assert oncall["tau_risk"] == pytest.approx(kept["tau"]) and "human_step_share" in oncall["scenarios"]["1"]
