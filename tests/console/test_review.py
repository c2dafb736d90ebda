"""Review a run takeover by takeover (docs/console.md, "Review a run"): the takeover list from a
transitions.log, the exact replay of logged episodes through a fresh libsumo env (a short real
``python -m hiril.train`` run into a tmp dir), and a real console process with --review in headless
Chromium: the page lists the run's takeovers and plays one (the timeline advances, the canvas changes).
HIRIL_REVIEW_SCREENSHOT=docs/img/console_review.png writes the screenshot of docs/console.md."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from console_helpers import free_port

from hiril.console.replay import RunLog, replay_episode
from hiril.metrics import COLLISION_GRACE_STEPS
from hiril.transport.messages import Transition
from hiril.up import procs

TRAIN = ["--episodes", "2", "--max-steps", "200", "--threshold", "fixed", "--tau-risk", "0.003",
         "--no-tensorboard", "--no-progress"]
"""A fixed tau_risk just under the untrained critic's DU: about two thirds of the steps go to the expert."""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("review") / "s0run"
    subprocess.run([sys.executable, "-m", "hiril.train", *TRAIN, "--run-dir", str(d)], check=True, timeout=300,
                   capture_output=True)
    return d


def tr(step: int, delta: int, *, collision: bool = False, done: bool = False, success: bool = False,
       du: float = 0.1) -> Transition:
    return Transition(sender="t", worker="w", episode=0, step=step, obs=b"\0" * 4, next_obs=b"\0" * 4, obs_shape=[1],
                      action=[0.0, 0.0], action_rl=[0.0, 0.0], action_h=[0.0, 0.0] if delta else None, reward=0.0,
                      reward_shaped=0.0, terminated=done, truncated=False, du_rl=du, du_h=None, delta=delta,
                      source="human" if delta else "rl", station="op-0" if delta else "",
                      info={"collision": collision, "success": success, "off_road": False})


def test_takeovers_are_the_runs_of_delta_with_trigger_du_and_outcome() -> None:
    g = COLLISION_GRACE_STEPS
    steps = ([tr(0, 0), tr(1, 1, du=0.7), tr(2, 1), tr(3, 0)]  # handed back, no collision within the grace
             + [tr(4 + k, 0) for k in range(g + 1)]
             + [tr(5 + g, 1, du=0.9)] + [tr(6 + g + k, 0) for k in range(g - 1)]
             + [tr(5 + 2 * g, 0, collision=True, done=True)])  # a collision 10 steps after the takeover ended
    run = RunLog(Path("."), {"seed": 3}, {("w", 0): steps})
    t = run.takeovers()
    assert [(x.start, x.steps, x.du_trigger, x.outcome, x.station) for x in t] == [
        (1, 2, 0.7, "handed_back", "op-0"), (5 + g, 1, 0.9, "collision", "op-0")]
    steps2 = [tr(0, 0), tr(1, 1), tr(2, 1, done=True, success=True)]
    assert RunLog(Path("."), {}, {("w", 0): steps2}).takeovers()[0].outcome == "success"
    assert RunLog(Path("."), {}, {("w", 0): steps2[:2]}).takeovers()[0].outcome == "log_ends"


def test_seed_of_embedded_and_hiril_up_workers() -> None:
    assert RunLog(Path("."), {"seed": 4}).seed_of("") == 4
    up = RunLog(Path("."), {"seed": 4, "runtime": "distributed", "up": {}})
    assert up.seed_of("sim-2") == 6  # hiril.up: worker i resets with seed + i
    with pytest.raises(KeyError, match="cannot be replayed"):
        up.seed_of("other")
    assert up.seed_of("other", {"other": 9}) == 9


def test_replaying_the_logged_actions_reproduces_the_logged_states_exactly(run_dir: Path) -> None:
    run = RunLog.read(run_dir)
    assert set(run.episodes) == {("", 0), ("", 1)}
    takeovers = run.takeovers()
    assert takeovers and all(t.source == "human" and t.station == "expert" for t in takeovers)
    for (worker, episode), steps in run.episodes.items():
        rep = replay_episode(run, worker, episode)
        assert rep.exact, rep.mismatches[:3]
        assert rep.checked == len(steps) and len(rep.scenes) == len(steps) + 1
        assert rep.seed == 0 * 100_003 + episode
    # the check can fail: another seed's world is not the logged one
    wrong = replay_episode(run, "", 0, seeds={"": 1})
    assert not wrong.exact and wrong.mismatches[0]["step"] == 0 and "obs" in wrong.mismatches[0]["what"]


def test_a_changed_action_is_reported_at_the_step_after_it(run_dir: Path) -> None:
    run = RunLog.read(run_dir)
    steps = run.episodes[("", 0)]
    k = 5
    steps[k] = Transition(**{**{f: getattr(steps[k], f) for f in steps[k].__struct_fields__},
                             "action": [1.0 if steps[k].action[0] < 0 else -1.0, steps[k].action[1]]})  # full lock
    rep = replay_episode(run, "", 0)
    assert rep.mismatches[0]["step"] == k and "next_obs" in rep.mismatches[0]["what"]


# -- a real console process in Chromium --------------------------------------------------------------
@pytest.fixture(scope="module")
def review_console(run_dir: Path) -> Iterator[str]:
    nowhere = f"tcp/127.0.0.1:{free_port()}"  # no stack: the review reads the run directory only
    p = procs.start("hiril.console", ["--zenoh", nowhere, "--port", "0", "--review", str(run_dir.parent),
                                      "--log-level", "INFO"], timeout_s=120, log_path=run_dir.parent / "console.log")
    try:
        yield next(x for x in p.lines if " READY " in x).split()[-1]
    finally:
        assert p.stop() == 0


def canvas(page: Any, cid: str) -> str:
    return str(page.evaluate(f"document.getElementById('{cid}').toDataURL()"))


@pytest.mark.browser
@pytest.mark.timeout(300)
def test_review_page_lists_the_takeovers_and_plays_one(browser: Any, review_console: str, run_dir: Path) -> None:
    want = RunLog.read(run_dir).takeovers()
    page = browser.new_context(viewport={"width": 1200, "height": 1000}).new_page()
    try:
        page.goto(review_console)
        assert "/review" in page.url
        page.wait_for_function(f"window.hirilReview.takeovers.length === {len(want)}", timeout=60_000)
        rows = page.locator("#takeovers tbody tr")
        assert rows.count() == len(want)
        first = rows.nth(0).inner_text()
        assert "expert" in first and want[0].outcome.replace("_", " ") in first
        assert f"{want[0].du_trigger:.3f}" in first
        rows.nth(0).click()
        page.wait_for_function("window.hirilReview.ep !== null && window.hirilReview.playing", timeout=120_000)
        assert "exact replay" in page.inner_text("#replay")
        s0, view0, du0 = page.evaluate("window.hirilReview.step"), canvas(page, "view"), canvas(page, "du")
        ego0 = page.evaluate("window.hirilReview.drawn.ego")
        page.wait_for_function(f"window.hirilReview.step >= {s0 + 8}", timeout=60_000)
        assert canvas(page, "view") != view0 and canvas(page, "du") != du0  # the car moved, the playhead too
        ego1 = page.evaluate("window.hirilReview.drawn.ego")
        assert (ego1["x"], ego1["y"]) != (ego0["x"], ego0["y"])
        # the takeover's own steps play with their labels: a person (the simulated expert) drove them
        # (one evaluation: playback goes on between two)
        shown = page.wait_for_function(
            "(window.hirilReview.drawn.source === 'human') ? {who: document.getElementById('who').textContent,"
            " intention: window.hirilReview.drawn.intention} : null", timeout=60_000).json_value()
        assert "expert drives" in shown["who"]
        if shot := os.environ.get("HIRIL_REVIEW_SCREENSHOT"):  # docs/img/console_review.png
            page.evaluate("document.getElementById('play').click()")  # pause on a takeover step
            page.screenshot(path=shot)
        assert shown["intention"]  # the run has last.pt: the intended path is drawn
    finally:
        page.context.close()
