"""Practice mode (docs/console.md, "Practice first"): the session on a real libsumo env, stepped by the
test (the alert rule, the fallback, the dead-man hand-back, the score), and a real console process with
--practice in headless Chromium with no stack at all (no router listens at its --zenoh endpoint): the page
loads, the alert comes, held keys drive the car, the episode ends with a score."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from console_helpers import free_port

from hiril.console.config import ConsoleConfig
from hiril.console.practice import FALLBACK, PracticeRules, PracticeSession, autopilot
from hiril.up import procs


def rules(**kw: Any) -> PracticeRules:
    return PracticeRules(**{"scenario": "0", "seed": 0, "alert": "danger", **kw})


def run_episode(session: PracticeSession, inputs: Any = None, max_steps: int = 2000) -> float:
    """Step the session's episode to its end at 0.1 s a step; ``inputs(now, session)`` may set the input."""
    now = 0.0
    session.start(now)
    for _ in range(max_steps):
        if session.done:
            return now
        now += 0.1
        if inputs is not None:
            inputs(now, session)
        session.step(now)
    raise AssertionError("the practice episode did not end")


def test_rules_come_from_the_console_config_and_bad_alert_is_refused() -> None:
    cfg = ConsoleConfig(practice_scenario="1", practice_seed=5, practice_alert="always", page_timeout_s=0.5)
    r = PracticeRules.from_config(cfg)
    assert (r.scenario, r.seed, r.alert, r.input_timeout_s) == ("1", 5, "always", 0.5)
    with pytest.raises(ValueError, match="practice-alert"):
        ConsoleConfig(practice_alert="sometimes")
    with pytest.raises(ValueError, match="practice-alert"):
        rules(alert="sometimes")


def test_danger_alert_then_fallback_brakes_and_the_deadman_hands_back_to_the_autopilot() -> None:
    msgs: list[dict[str, Any]] = []
    s = PracticeSession(rules(), msgs.append)
    try:
        run_episode(s)  # nobody at the keys
        leases = [m for m in msgs if m["t"] == "lease"]
        assert leases and leases[0]["event"] == "grant" and leases[0]["reason"] == "danger"
        # the first revoke is the dead-man's, after the gate's 1 s grace of braking
        grant_i = msgs.index(leases[0])
        revoke_i = next(i for i, m in enumerate(msgs) if m["t"] == "lease" and m["event"] == "revoke")
        assert msgs[revoke_i]["reason"] == "deadman"
        braked = [m for m in msgs[grant_i:revoke_i] if m["t"] == "scene" and m["action"] is not None]
        assert braked and all(m["action"] == list(FALLBACK) for m in braked)
        assert len(braked) == 10  # 1 s of 0.1 s steps
        score = [m for m in msgs if m["t"] == "score"][-1]["score"]
        assert score["alerts"] == len([m for m in leases if m["event"] == "grant"])
        assert score["answered"] == 0 and score["seconds_in_control"] == 0 and score["reaction_s_mean"] is None
        assert score["fallback_s"] >= 1.0
    finally:
        s.close()


def test_held_input_drives_scores_lane_keeping_and_reaction() -> None:
    msgs: list[dict[str, Any]] = []
    s = PracticeSession(rules(alert="always", scenario="1"), msgs.append)  # S1: an empty road
    try:
        def hold_left(now: float, sess: PracticeSession) -> None:
            if now >= 0.45:  # answered 0.35 s after the alert of the first step (t = 0.1)
                sess.set_input(1.0, 0.0, True, now)

        run_episode(s, hold_left)
        score = [m for m in msgs if m["t"] == "score"][-1]["score"]
        assert score["end"] == "off_road"  # full left steer leaves the road
        assert score["alerts"] == 1 and score["answered"] == 1
        assert score["reaction_s_mean"] == pytest.approx(0.4, abs=1e-6)  # first held input at 0.5 vs alert 0.1
        driven = [m for m in msgs if m["t"] == "scene" and m["action"] == [1.0, 0.0]]
        assert score["seconds_in_control"] == pytest.approx(0.1 * len(driven))
        assert score["lane_offset_mean_m"] > 0 and 0 <= score["lane_kept"] < 1
        assert driven[-1]["scene"]["ego"]["steer"] > 0  # steer +1 is left
    finally:
        s.close()


def test_autopilot_keeps_its_lane_on_an_empty_road() -> None:
    from hiril.env import DriveEnv
    from hiril.operators.expert import ExpertConfig

    env = DriveEnv("1")  # S1: no traffic
    try:
        env.reset(seed=0)
        for _ in range(60):
            _, _, term, trunc, _ = env.step(autopilot(env.scene(), ExpertConfig()))
            assert not term and not trunc
        assert abs(env.scene().ego.lateral_offset) < 0.3
    finally:
        env.close()


# -- a real console process in Chromium --------------------------------------------------------------
@pytest.fixture(scope="module")
def practice_console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    logs = tmp_path_factory.mktemp("practice")
    nowhere = f"tcp/127.0.0.1:{free_port()}"  # no router, learner, gate or worker anywhere
    p = procs.start("hiril.console", ["--zenoh", nowhere, "--port", "0", "--practice", "--practice-alert",
                                      "always", "--practice-scenario", "1", "--log-level", "INFO"], timeout_s=120,
                    log_path=logs / "console.log")
    try:
        yield next(x for x in p.lines if " READY " in x).split()[-1], logs
    finally:
        assert p.stop() == 0


@pytest.mark.browser
@pytest.mark.timeout(240)
def test_practice_runs_with_no_stack_keys_drive_and_the_episode_ends_with_a_score(
        browser: Any, practice_console: tuple[str, Path]) -> None:
    url, logs = practice_console
    page = browser.new_context(viewport={"width": 1100, "height": 720}).new_page()
    try:
        page.goto(url)
        assert page.url.endswith("/practice")  # --practice: / is the practice page
        page.fill("#operator", "alice")
        page.click("#connect")
        # the alert (rule "always": the first step asks), visible and heard
        page.wait_for_function("window.hirilPractice.driver === 'you' && !document.getElementById('alert').hidden"
                               " && window.hirilPractice.beeps >= 1 && window.hirilPractice.cur !== null",
                               timeout=60_000)
        before = page.evaluate("window.hirilPractice.cur.ego")
        page.keyboard.down("ArrowLeft")
        page.wait_for_function("window.hirilPractice.cur.ego.steer > 0.05", timeout=30_000)  # left = +steer
        page.wait_for_function("window.hirilPractice.score !== null", timeout=60_000)
        page.keyboard.up("ArrowLeft")
        score = page.evaluate("window.hirilPractice.score")
        assert score["end"] == "off_road" and score["answered"] == 1 and score["seconds_in_control"] > 0
        assert score["lane_offset_mean_m"] > 0
        last = page.evaluate("window.hirilPractice.cur.ego")
        assert last["d"] > before["d"] + 1.0  # it went left, across the lanes
        assert page.is_visible("#score") and "off road" in page.inner_text("#sc-end")
        assert "collisions" in page.inner_text("#sc-table")
        if shot := os.environ.get("HIRIL_PRACTICE_SCREENSHOT"):  # docs/img/console_practice.png
            page.screenshot(path=shot)
        page.click("#next")
        page.wait_for_function("window.hirilPractice.episode === 1 && window.hirilPractice.cur !== null",
                               timeout=60_000)
        assert not page.is_visible("#score")
    finally:
        page.context.close()
    assert not list(logs.rglob("transitions.log"))  # practice writes no transition


# -- --practice-checkpoint: a run's policy drives, its DU asks ------------------------------------------
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("ckpt") / "run"
    subprocess.run([sys.executable, "-m", "hiril.train", "--episodes", "1", "--max-steps", "50", "--threshold",
                    "fixed", "--tau-risk", "0.004", "--no-tensorboard", "--no-progress", "--run-dir", str(d)],
                   check=True, timeout=300, capture_output=True)
    return d / "checkpoints" / "last.pt"


def test_a_checkpoints_policy_drives_and_its_du_over_tau_asks(checkpoint: Path) -> None:
    import torch

    from hiril.agents import agent_from_state
    from hiril.console.policy_child import TorchChild, act

    child, seen = TorchChild(), []

    def policy(obs: Any) -> Any:
        out = child.call(act, str(checkpoint), obs.tolist())
        seen.append((obs.copy(), out))
        return out

    msgs: list[dict[str, Any]] = []
    s = PracticeSession(rules(alert="du", checkpoint=str(checkpoint)), msgs.append, policy=policy)
    try:
        now = 0.0
        s.start(now)
        for _ in range(40):
            now += 0.1
            s.step(now)
            if s.done:
                break
    finally:
        s.close()
        child.close()
    agent = agent_from_state(torch.load(checkpoint, weights_only=False)["agent"], seen[0][0].shape, 2)
    for obs, (a, du, tau) in seen:  # the child's answer is the checkpoint's greedy policy, and its tau
        assert a == pytest.approx(agent.fast_policy(1).actor(obs[None])[0].tolist(), abs=1e-6)
        assert du >= 0 and tau == pytest.approx(0.004)
    asked = [d[3] for d in s.decisions]
    assert all(a == (du > tau) for _, du, tau, a in s.decisions)  # the gate's rule, Eq. (23)
    assert any(asked) and not all(asked)  # both sides of tau were met
    grants = [m for m in msgs if m["t"] == "lease" and m["event"] == "grant"]
    assert grants and all(g["reason"] == "du" for g in grants)
    scenes = [m for m in msgs if m["t"] == "scene" and m["action"] is not None]
    assert all(m["du"] is not None and m["tau"] == pytest.approx(0.004) for m in scenes)
    assert len(scenes) == len(seen)  # the policy is asked every step, whoever drives
    driven = [(m["action"], out[0]) for m, (_, out) in zip(scenes, seen) if m["driver"] == "auto"]
    assert driven and all(a == pytest.approx(p) for a, p in driven)  # it drove some steps, with its actions
