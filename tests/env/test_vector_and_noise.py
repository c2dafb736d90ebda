"""Process-based vector envs (spawn) and the control-noise wrapper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hiril.env import ControlNoise


def _make():
    import hiril.env  # noqa: F401  (registers the ids in the spawned process)

    return gym.make("hiril/Drive-S0-v0")


@pytest.mark.timeout(120)
def test_async_vector_env_spawn_two_envs():
    venv = gym.vector.AsyncVectorEnv([_make, _make], context="spawn")
    try:
        obs, info = venv.reset(seed=[1, 2])
        assert obs.shape == (2, 66) and list(info["scenario"]) == ["s0", "s0"]
        assert not np.array_equal(obs[0], obs[1])  # different seeds, different initial speeds
        for _ in range(5):
            obs, rew, term, trunc, info = venv.step(np.zeros((2, 2), np.float32))
        assert obs.shape == (2, 66) and rew.shape == (2,) and np.all(rew > 0)
    finally:
        venv.close()


def test_control_noise_statistics_and_seeding(make_env):
    env = ControlNoise(make_env("s1"), std_fraction=0.05, seed=0)
    samples = np.stack([env.action(np.zeros(2, np.float32)) for _ in range(4000)])
    assert samples.mean(axis=0) == pytest.approx([0.0, 0.0], abs=0.01)
    assert samples.std(axis=0) == pytest.approx([0.1, 0.1], rel=0.05)  # 5% of the range [-1, 1]
    env.reset(seed=4)
    first = [env.action(np.zeros(2)) for _ in range(3)]
    env.reset(seed=4)
    assert np.array_equal(np.stack(first), np.stack([env.action(np.zeros(2)) for _ in range(3)]))
    assert np.all(np.abs(env.action(np.ones(2))) <= 1.0)  # stays in the action space


def test_control_noise_needs_box_actions():
    with pytest.raises(TypeError, match="Box"):
        ControlNoise(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="std_fraction"):
        ControlNoise(gym.make("Pendulum-v1"), std_fraction=2.0)
