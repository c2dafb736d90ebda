"""Simulated operators (paper §6.3): expert > novice > random, erroneous = 25% random actions."""

from __future__ import annotations

import numpy as np
import pytest

from hiril.env import DriveEnv
from hiril.operators.models import DangerMonitor, ErroneousOperator, NoviceOperator, make_operator


def _drive(env: DriveEnv, model: str, seeds: range) -> tuple[float, float]:
    """Mean return and success rate of ``model`` driving whole episodes alone."""
    op = make_operator(model, seed=0)
    rets, succ = [], []
    for seed in seeds:
        env.reset(seed=seed)
        op.reset(seed)
        ret, done = 0.0, False
        while not done:
            _, r, term, trunc, info = env.step(op.act(env.scene()))
            ret += r
            done = term or trunc
        rets.append(ret)
        succ.append(info["success"])
    return float(np.mean(rets)), float(np.mean(succ))


@pytest.fixture(scope="module")
def env_s3():
    env = DriveEnv("s3")
    yield env
    env.close()


def test_novice_is_worse_than_expert_and_safer_than_random(env_s3: DriveEnv) -> None:
    seeds = range(6)
    expert_ret, expert_succ = _drive(env_s3, "expert", seeds)
    novice_ret, novice_succ = _drive(env_s3, "novice", seeds)
    random_ret, random_succ = _drive(env_s3, "random", seeds)
    assert expert_succ == 1.0
    assert novice_ret < expert_ret - 3.0, (novice_ret, expert_ret)
    assert novice_succ > random_succ and novice_ret > random_ret + 30.0, (novice_ret, random_ret)


def test_erroneous_operator_replaces_a_quarter_of_its_actions(env_s3: DriveEnv) -> None:
    env_s3.reset(seed=0)
    op = ErroneousOperator(seed=1)
    scene = env_s3.scene()
    n = 2000
    for _ in range(n):
        op.act(scene)
    assert abs(op.errors / n - 0.25) < 0.03


def test_novice_reacts_late_at_each_takeover(env_s3: DriveEnv) -> None:
    env_s3.reset(seed=0)
    op = NoviceOperator(seed=0)
    acts = []
    for _ in range(10):
        acts.append(op.act(env_s3.scene()))
        env_s3.step(np.array([0.0, 0.3], dtype=np.float32))
    reaction_steps = int(round(op.config.reaction_s / 0.1))
    assert all(np.all(a == 0) for a in acts[:reaction_steps])
    assert any(np.any(a != 0) for a in acts[reaction_steps:])


def test_danger_monitor_grabs_the_wheel_before_a_crash(env_s3: DriveEnv) -> None:
    env_s3.reset(seed=0)
    monitor = DangerMonitor()
    assert not monitor.wants_control(env_s3.scene())  # calm start
    first_alarm = None
    for step in range(400):  # floor it, wheel straight: into the traffic ahead or off the curve
        _, _, term, trunc, info = env_s3.step(np.array([0.0, 1.0], dtype=np.float32))
        if first_alarm is None and monitor.wants_control(env_s3.scene()):
            first_alarm = step
        if term or trunc:
            break
    assert info["collision"] or info["off_road"], "the straight-line full-throttle drive must fail"
    assert first_alarm is not None and step - first_alarm >= 3, (
        "a watching operator intervenes >= 0.3 s before the failure")


def test_unknown_operator_name_lists_the_choices() -> None:
    with pytest.raises(ValueError, match="expert"):
        make_operator("pro")
