"""``hiril.evaluate --operator NAME``: the policy tested with a simulated operator on call, given the
steps the run's takeover rule (Eq. 23 at a fixed tau, the minimum hold, the look-ahead) hands it.
A real run of the CLI, a real env (libsumo)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hiril.train.evaluate import EvalConfig, evaluate


def _run(args: list[str], timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("oncall") / "hiril"
    out = _run(["-m", "hiril.train", "--algo", "hiril", "--episodes", "1", "--max-steps", "120",
                "--learning-starts", "64", "--run-dir", str(run), "--no-progress", "--eval-every", "0"])
    assert out.returncode == 0, out.stderr[-3000:]
    return run


def test_with_the_expert_on_every_step_the_policy_is_driven_as_the_expert_drives(run: Path) -> None:
    """tau 0: every step's DU is above it, so the expert drives them all, and S1 (the empty road)
    is driven to the goal in every episode whatever the barely trained policy would do."""
    res = evaluate(EvalConfig(run=run, scenarios="1", episodes=2, operator="expert", tau_risk=0.0, progress=False))
    row = res["scenarios"]["1"]
    assert row["success_rate"] == 1.0 and row["human_step_share"] > 0.95
    assert res["operator"] == "expert" and res["tau_risk"] == 0.0
    assert (run / "eval_operator-expert.json").exists() and "operator's steps" in (
        run / "eval_operator-expert.md").read_text()


def test_an_operator_never_asked_leaves_the_greedy_evaluation_as_it_is(run: Path) -> None:
    """A tau no DU reaches and no look-ahead: the rule hands nothing over, and the episodes are the
    policy-alone evaluation's to the metre (the same greedy decisions on the same seeds)."""
    alone = evaluate(EvalConfig(run=run, scenarios="2", episodes=2, progress=False, out=run / "alone.json"))
    never = evaluate(EvalConfig(run=run, scenarios="2", episodes=2, operator="expert", tau_risk=1e9,
                                lookahead_steps=0, progress=False, out=run / "never.json"))
    a, n = alone["scenarios"]["2"], never["scenarios"]["2"]
    assert n["human_step_share"] == 0.0 and n["takeovers_per_episode"] == 0.0
    assert (n["success_rate"], n["mean_distance_m"], n["mean_reward"]) == (
        a["success_rate"], a["mean_distance_m"], a["mean_reward"])
    assert "human_step_share" not in a  # the policy alone: no operator's share in the row


def test_operator_options_are_checked_and_a_bad_request_says_what_to_change(run: Path) -> None:
    with pytest.raises(ValueError, match="only with --operator"):
        EvalConfig(run=run, tau_risk=0.1)
    with pytest.raises(ValueError, match="--operator must be 'none' or one of"):
        EvalConfig(run=run, operator="robot")
    with pytest.raises(ValueError, match="films the policy alone"):
        EvalConfig(run=run, operator="expert", video=run / "v")
    out = _run(["-m", "hiril.evaluate", "--run", str(run), "--checkpoint", "none.pt", "--operator", "expert",
                "--scenarios", "1", "--episodes", "1", "--no-progress"])
    assert out.returncode != 0 and "none.pt" in out.stderr


def test_each_episode_on_call_looks_ahead_on_its_own_scenarios_road(run: Path) -> None:
    """One episode per scenario: the look-ahead's rollout model is the episode's own road (S1's
    100 m goal, then R3's 140 m bend), not the one an earlier scenario's episode of the same number had."""
    from hiril.train.evaluate import OnCall, env_for_run, load_policy

    cfg = json.loads((run / "config.json").read_text())
    goals = []
    on_call = None
    for scen in ("1", "r3"):
        env = env_for_run(cfg, scen)
        try:
            if on_call is None:
                agent = load_policy(run, "last.pt", env.observation_space.shape, 2)
                on_call = OnCall(agent, cfg, "expert", 1e9, 20, seed=0)
            on_call.episode(env, 10_000, 0)
            (_, model), = on_call.gate.lookahead._models._models.values()
            goals.append(model.goal_distance)
        finally:
            env.close()
    assert goals[0] == pytest.approx(100.0, abs=1.0) and goals[1] == pytest.approx(140.0, abs=1.0)
