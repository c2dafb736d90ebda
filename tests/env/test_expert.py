"""The expert driver implements the Operator protocol and solves the scenarios on real SUMO."""

from __future__ import annotations

import numpy as np
import pytest

from hiril.operators.base import Operator
from hiril.operators.expert import ExpertConfig, ExpertDriver, LongitudinalConfig, idm_accel


def _episode(env, expert, seed: int) -> dict:
    env.reset(seed=seed)
    expert.reset(seed)
    for _ in range(env.max_steps + 1):
        action = expert.act(env.scene())
        assert action.dtype == np.float32 and action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        _, _, term, trunc, info = env.step(action)
        if term or trunc:
            return info
    pytest.fail("episode did not end within the time limit")


def test_expert_is_an_operator():
    assert isinstance(ExpertDriver(), Operator) and ExpertDriver().name == "expert"


@pytest.mark.parametrize("scenario, seeds", [("s0", (0, 1, 2)), ("s1", (0,)), ("s5", (0, 1)),
                                             ("r1", (0,)), ("r2", (0,)), ("r3", (0,))])
def test_expert_reaches_goal(make_env, scenario, seeds):
    env = make_env(scenario)
    expert = ExpertDriver()
    for seed in seeds:
        info = _episode(env, expert, seed)
        assert info["success"] and info["goal_reached"] and not info["collision"], (scenario, seed, info)
        assert info["distance_travelled"] >= env.spec_.goal_distance_m >= 100.0


def test_expert_changes_lane_behind_slow_truck(make_env, write_spec, base_spec):
    spec = base_spec(ego={"s": 10.0, "lane": 1, "speed": 5.0},
                     traffic=[{"type": "truck", "lane": 1, "s": 30.0, "speed": 2.0}])
    env = make_env(str(write_spec(spec)))
    expert = ExpertDriver()
    lanes = set()
    env.reset(seed=0)
    for _ in range(env.max_steps):
        _, _, term, trunc, info = env.step(expert.act(env.scene()))
        lanes.add(env.scene().ego.lane_index)
        if term or trunc:
            break
    assert info["success"] and lanes != {1}  # it overtook the truck in another lane


def test_idm_brakes_for_close_slow_leader():
    cfg = LongitudinalConfig()
    assert idm_accel(5.0, None, 0.0, cfg) > 0
    assert idm_accel(5.0, 4.0, 0.0, cfg) < -cfg.comfort_decel
    assert idm_accel(cfg.desired_speed, None, 0.0, cfg) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="desired_speed"):
        ExpertConfig(longitudinal=LongitudinalConfig(desired_speed=0.0))


def test_expert_with_moveto_placement_and_bad_placement_name():
    from hiril.env import DriveEnv, EnvConfig

    env = DriveEnv("s0", config=EnvConfig(ego_placement="moveTo"))
    try:
        info = _episode(env, ExpertDriver(), seed=0)
        assert info["success"] and not info["collision"]
    finally:
        env.close()
    with pytest.raises(ValueError, match="ego_placement"):
        EnvConfig(ego_placement="teleport")
