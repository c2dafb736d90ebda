"""Operator workload and quality (hiril.metrics.OperatorWorkload, the gate's per-station books, and
EpisodeRecorder's takeovers_collided): a scripted sequence of alerts, inputs, hand-backs, steps
and collisions gives the numbers worked out by hand; the console groups the gate's metrics per
station for the page."""

from __future__ import annotations

import pytest

from hiril.console.bridge import workload_for_page
from hiril.metrics import COLLISION_GRACE_STEPS, EpisodeRecorder, OperatorWorkload, episode_scalars


def rl_steps(w: OperatorWorkload, worker: str, n: int, collide_last: bool = False, success: bool = False) -> None:
    for i in range(n):
        last = i == n - 1
        w.step(worker, "", collision=collide_last and last, done=last and (collide_last or success), success=success)


def test_a_scripted_shift_gives_the_hand_worked_numbers() -> None:
    w = OperatorWorkload(window=4)
    # alice: alerted at 0.0 on sim-0, released key at 0.4 (inactive), first held key at 0.6: reaction 0.6 s
    w.granted("alice", "sim-0", 0.0)
    w.input("alice", "sim-0", 0.4, active=False)
    w.input("alice", "sim-0", 0.6, active=True)
    w.input("alice", "sim-0", 0.8, active=True)  # only the first active input counts
    for _ in range(5):
        w.step("sim-0", "alice", collision=False, done=False)
    w.ended("alice", "sim-0", 1.1)  # hand-back after 1.1 s in control
    rl_steps(w, "sim-0", 4, collide_last=True)  # the policy crashes 4 steps later: within the grace
    # bob: alerted at 2.0 on sim-1, answers at 2.3, drives 2 steps, hands back at 2.5
    w.granted("bob", "sim-1", 2.0)
    w.input("bob", "sim-1", 2.3, active=True)
    w.step("sim-1", "bob", collision=False, done=False)
    w.step("sim-1", "bob", collision=False, done=False)
    w.ended("bob", "sim-1", 2.5)
    rl_steps(w, "sim-1", COLLISION_GRACE_STEPS)  # the grace passes without a collision: judged clean
    rl_steps(w, "sim-1", 1, collide_last=True)  # a crash after the grace is not bob's
    # alice again on sim-0's next episode: never presses a key; the gate revokes at 3.5 (silence)
    w.granted("alice", "sim-0", 3.0)
    w.input("alice", "sim-0", 3.2, active=False)
    w.ended("alice", "sim-0", 3.5)
    rl_steps(w, "sim-0", 3, success=True)  # the episode ends in success: the takeover is judged clean
    got = w.summary(now=10.0)
    a, b = got["alice"], got["bob"]
    assert (a.takeovers, a.answered, a.steps, a.judged) == (2, 1, 5, 2)
    assert a.reaction_s_p50 == pytest.approx(0.6) and a.reaction_s_mean == pytest.approx(0.6)
    assert a.held_s == pytest.approx(1.1 + 0.5)
    assert a.collision_free == pytest.approx(0.5)  # one of two ended in a collision
    assert (b.takeovers, b.answered, b.steps, b.judged, b.collision_free) == (1, 1, 2, 1, 1.0)
    assert b.reaction_s_p50 == pytest.approx(0.3) and b.held_s == pytest.approx(0.5)
    # rolling success over the 3 finished episodes (crash, crash, success): 1/3. Both started at 0.
    assert w.success_rate == pytest.approx(1 / 3)
    assert a.effort_s_per_pp == pytest.approx(1.6 / (100 / 3))  # 1.6 s for 33.3 points
    assert b.effort_s_per_pp == pytest.approx(0.5 / (100 / 3))
    m = w.as_metrics(10.0)
    assert m["human/station/alice/takeovers"] == 2 and m["human/success_rolling"] == pytest.approx(1 / 3)
    assert m["human/station/bob/reaction_s_p50"] == pytest.approx(0.3)


def test_open_lease_time_counts_and_undefined_figures_stay_out() -> None:
    w = OperatorWorkload()
    w.granted("carol", "sim-0", 5.0)
    s = w.summary(now=7.5)["carol"]
    assert s.held_s == pytest.approx(2.5) and s.answered == 0 and s.judged == 0
    assert s.reaction_s_p50 is None and s.collision_free is None and s.effort_s_per_pp is None
    m = w.as_metrics(7.5)
    assert "human/station/carol/reaction_s_p50" not in m and m["human/station/carol/held_s"] == pytest.approx(2.5)


def test_a_collision_while_the_operator_drives_and_the_episode_end_judge_at_once() -> None:
    w = OperatorWorkload()
    w.granted("dan", "sim-0", 0.0)
    w.input("dan", "sim-0", 0.2, active=True)
    w.step("sim-0", "dan", collision=True, done=True)
    w.ended("dan", "sim-0", 0.3)  # the gate releases after the episode's end
    assert w.summary(1.0)["dan"].collision_free == 0.0
    w.granted("dan", "sim-1", 1.0)
    w.step("sim-1", "dan", collision=False, done=True, success=True)
    w.ended("dan", "sim-1", 1.2)
    w.granted("dan", "sim-2", 2.0)
    w.worker_gone("sim-2")
    w.ended("dan", "sim-2", 2.1)  # its worker left: the episode ended without a collision
    s = w.summary(3.0)["dan"]
    assert (s.judged, s.collision_free) == (3, pytest.approx(2 / 3))
    # preemption: the first holder's lease ends when the second one's begins
    w.granted("erin", "sim-3", 4.0)
    w.ended("erin", "sim-3", 4.5)
    w.granted("fay", "sim-3", 4.5)
    assert w.summary(5.0)["erin"].held_s == pytest.approx(0.5) and w.summary(5.0)["fay"].held_s == pytest.approx(0.5)


@pytest.mark.parametrize("rl_after, collided", [(COLLISION_GRACE_STEPS, 1), (COLLISION_GRACE_STEPS + 1, 0)])
def test_episode_recorder_counts_a_takeover_that_ended_in_the_collision(rl_after: int, collided: int) -> None:
    rec = EpisodeRecorder(0)
    for _ in range(5):
        rec.step(0.0, 0.0, True, {"collision": False})
    for i in range(rl_after):
        rec.step(0.0, 0.0, False, {"collision": i == rl_after - 1})
    m = rec.finish()
    assert m.takeovers == 1 and m.takeovers_collided == collided
    assert episode_scalars(m.to_dict())["human/takeovers_collided"] == collided


def test_a_collision_without_a_takeover_is_nobodys_takeover() -> None:
    rec = EpisodeRecorder(0)
    rec.step(0.0, 0.0, False, {"collision": True})
    assert rec.finish().takeovers_collided == 0


def test_the_page_gets_the_gates_figures_per_station() -> None:
    page = workload_for_page({"human/station/con-a-0/takeovers": 3.0, "human/station/con-a-0/held_s": 4.5,
                              "human/station/op-0/takeovers": 1.0, "human/success_rolling": 0.25,
                              "human/steps": 9.0, "gate/tau": 0.1})
    assert page == {"t": "workload", "success_rolling": 0.25,
                    "stations": {"con-a-0": {"takeovers": 3.0, "held_s": 4.5}, "op-0": {"takeovers": 1.0}}}
