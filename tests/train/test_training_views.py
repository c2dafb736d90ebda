"""What the agent sees in training: --obs-noise (noisy observations of the given std),
--sensor-range (vehicles beyond a per-episode range hidden); the operator and the periodic
evaluation see the clean observation; hiril.evaluate uses the run's own (gaps or centre
offsets); bad values are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hiril.agents.options import LearnConfig
from hiril.env.training_view import ViewConfig
from hiril.train.loop import TrainConfig, Trainer


def _replay_obs(tmp_path: Path, name: str, noise: float) -> tuple[np.ndarray, Trainer]:
    cfg = TrainConfig(algo="hiril", seed=1, episodes=1, max_steps=40, learn=LearnConfig(learning_starts=10**6),
                      view=ViewConfig(obs_noise=noise),
                      eval_every=0, eval_episodes=1, threads=1, progress=False, run_dir=tmp_path / name)
    tr = Trainer(cfg)
    tr.run_episode()
    return tr.replay._data["obs"][: len(tr.replay)].copy(), tr


def test_obs_noise_perturbs_what_the_agent_sees_by_the_given_std(tmp_path: Path) -> None:
    clean, tr = _replay_obs(tmp_path, "clean", 0.0)
    clean_eval = tr.periodic_eval()
    tr.close()
    noisy, tr = _replay_obs(tmp_path, "noisy", 0.1)
    try:
        # The same reset seed gives the same first state: the stored s_0 differs by the noise only.
        d = noisy[0] - clean[0]
        inside = np.abs(clean[0]) < 4.5  # away from the clip at +-5
        assert 0.07 < d[inside].std() < 0.13 and abs(d[inside].mean()) < 0.05
        # No update ran, so both agents have the seed's initial weights: on clean observations their
        # greedy validation episodes are the same.
        row = tr.periodic_eval()
        assert {k: v for k, v in row.items()} == {k: v for k, v in clean_eval.items()}
    finally:
        tr.close()


def test_negative_obs_noise_is_refused() -> None:
    with pytest.raises(ValueError, match="obs_noise must be >= 0"):
        TrainConfig(view=ViewConfig(obs_noise=-0.1))


def test_sensor_range_hides_only_the_vehicles_beyond_the_episode_range(tmp_path: Path) -> None:
    from hiril.env.observation import EGO_FEATURES, VEHICLE_FEATURES

    cfg = TrainConfig(algo="hiril", seed=2, episodes=1, max_steps=60, learn=LearnConfig(learning_starts=10**6),
                      view=ViewConfig(sensor_range=(12.0, 12.0)),
                      eval_every=0, threads=1, progress=False, run_dir=tmp_path / "r")
    tr = Trainer(cfg)
    try:
        obs, _ = tr.env.reset(seed=5)
        assert tr.view.reset() == 12.0
        seen = tr.view(obs)
        slots, kept = (obs[EGO_FEATURES:].reshape(-1, VEHICLE_FEATURES),
                       seen[EGO_FEATURES:].reshape(-1, VEHICLE_FEATURES))
        dist = np.hypot(slots[:, 1], slots[:, 2]) * 30.0
        near = (slots[:, 0] > 0.5) & (dist <= 12.0)
        assert near.any() and (~near & (slots[:, 0] > 0.5)).any(), "S0 at reset has vehicles on both sides of 12 m"
        np.testing.assert_array_equal(kept[near], slots[near])  # the near ones untouched
        assert (kept[~near] == 0).all()  # the far ones read as absent slots
        np.testing.assert_array_equal(seen[:EGO_FEATURES], obs[:EGO_FEATURES])  # the ego's own features untouched
    finally:
        tr.close()


def test_bad_sensor_range_is_refused_and_bev_runs_without_it(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="0 <= lo <= hi"):
        TrainConfig(view=ViewConfig(sensor_range=(30.0, 10.0)))
    assert TrainConfig().view.sensor_range == (0.0, 60.0)  # the default
    tr = Trainer(TrainConfig(obs="bev", episodes=1, eval_every=0, threads=1, progress=False, run_dir=tmp_path / "bev"))
    try:
        obs, _ = tr.env.reset(seed=1)
        tr.view.reset()
        np.testing.assert_array_equal(tr.view(obs), obs)  # the raster has no vehicle slots to hide
    finally:
        tr.close()


def test_evaluation_uses_the_observation_the_run_trained_on() -> None:
    from hiril.train.evaluate import env_for_run

    for cfg, gaps in (({"obs": "kinematic", "obs_gaps": True}, True), ({"obs": "kinematic", "obs_gaps": False}, False),
                      ({"obs": "kinematic"}, False)):  # a run from before the switch: centre offsets
        env = env_for_run(cfg, "s0")
        try:
            assert env.cfg.obs_gaps is gaps
        finally:
            env.close()
    assert TrainConfig().obs_gaps  # new runs: gaps
    for cfg, slots in (({"obs": "kinematic", "obs_gaps": True, "obs_slots": "lanes"}, "lanes"),
                       ({"obs": "kinematic", "obs_gaps": True}, "nearest")):  # a run from before obs_slots
        env = env_for_run(cfg, "s0")
        try:
            assert env.cfg.obs_slots == slots
        finally:
            env.close()


def test_obs_slots_option_is_checked_and_reaches_the_trainer_and_sim_envs(tmp_path: Path) -> None:
    from hiril.env.observation import EGO_FEATURES, VEHICLE_FEATURES
    from hiril.sim.worker import SimConfig

    for make in (TrainConfig, lambda **kw: SimConfig(zenoh="tcp/127.0.0.1:7447", **kw)):
        with pytest.raises(ValueError, match="--obs-slots must be one of"):
            make(obs_slots="roles")
        assert make().obs_slots == "lanes"
    tr = Trainer(TrainConfig(obs_slots="lanes", episodes=1, eval_every=0, threads=1, progress=False,
                             run_dir=tmp_path / "lanes"))
    try:
        obs, _ = tr.env.reset(seed=0)
        assert tr.env.cfg.obs_slots == "lanes"
        ahead = obs[EGO_FEATURES:EGO_FEATURES + VEHICLE_FEATURES]
        assert ahead[0] == 1.0 and ahead[1] > 0 and ahead[2] == 0.0  # block 0: S0's leader, straight ahead
    finally:
        tr.close()


def test_sim_worker_publishes_the_training_view_per_episode_reproducibly() -> None:
    """hiril.sim applies the same view as the trainer, re-seeded per episode; off with None."""
    from hiril.env import DriveEnv
    from hiril.env.observation import EGO_FEATURES, VEHICLE_FEATURES
    from hiril.env.training_view import TrainingView
    from hiril.sim.worker import SimConfig, episode_seed

    assert SimConfig(zenoh="tcp/127.0.0.1:7447").view == TrainConfig().view  # same default
    with pytest.raises(ValueError, match="0 <= lo <= hi"):
        SimConfig(zenoh="tcp/127.0.0.1:7447", view=ViewConfig(sensor_range=(5.0, 1.0)))
    env = DriveEnv("s0")
    try:
        obs, _ = env.reset(seed=episode_seed(0, 3))
        space = env.observation_space
        a, b = (TrainingView((0.0, 60.0), 0.0, 0, space.low, space.high) for _ in range(2))
        ranges = [a.reset(episode_seed(0, e)) for e in range(20)]
        assert len(set(ranges)) == 20 and all(0.0 <= r <= 60.0 for r in ranges)
        assert b.reset(episode_seed(0, 3)) == ranges[3]  # a restarted worker: episode 3 as before
        a.reset(episode_seed(0, 3))
        np.testing.assert_array_equal(a(obs), b(obs))
        hidden = a(obs)[EGO_FEATURES:].reshape(-1, VEHICLE_FEATURES)[:, 0] < 0.5
        shown = obs[EGO_FEATURES:].reshape(-1, VEHICLE_FEATURES)[:, 0] > 0.5
        far = np.hypot(*obs[EGO_FEATURES:].reshape(-1, VEHICLE_FEATURES)[:, 1:3].T) * 30.0 > ranges[3]
        np.testing.assert_array_equal(hidden & shown, far & shown)
        off = TrainingView(None, 0.0, 0, space.low, space.high)
        off.reset(1)
        assert not off.active and off(obs) is obs
    finally:
        env.close()
