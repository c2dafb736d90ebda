"""Seeded resets are deterministic: two libsumo envs (one after the other) and re-seeding the same
env reproduce the trajectory exactly (libsumo against traci: tests/env/test_backends.py)."""

from __future__ import annotations

import numpy as np

from hiril.env import DriveEnv
from hiril.operators.expert import ExpertDriver


def _rollout(env: DriveEnv, seed: int, steps: int = 60) -> tuple[np.ndarray, list[float], list]:
    obs, _ = env.reset(seed=seed)
    expert = ExpertDriver()
    expert.reset(seed)
    frames, rewards = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(expert.act(env.scene()))
        frames.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.stack(frames), rewards, [(o.id, o.x, o.y, o.speed) for o in env.scene().others]


def test_two_envs_same_seed_identical_trajectories():
    env = DriveEnv("s5")
    try:
        first = _rollout(env, seed=11)
    finally:
        env.close()
    env = DriveEnv("s5")
    try:
        second = _rollout(env, seed=11)
    finally:
        env.close()
    np.testing.assert_array_equal(first[0], second[0])
    assert first[1] == second[1] and first[2] == second[2]


def test_reseeding_reproduces_after_other_episodes(make_env):
    env = make_env("s3")
    a = _rollout(env, seed=5)
    b = _rollout(env, seed=6)
    c = _rollout(env, seed=5)
    np.testing.assert_array_equal(a[0], c[0])
    assert a[1] == c[1] and a[2] == c[2]
    assert a[2] != b[2]  # a different seed gives different traffic
