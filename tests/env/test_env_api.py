"""Gymnasium contract of DriveEnv on real SUMO: check_env on every id, spaces, info, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

from hiril.env import DriveEnv, Scene
from hiril.env.reward import TERMS
from hiril.operators.expert import ExpertDriver

IDS = [f"hiril/Drive-S{i}-v0" for i in range(6)]
STEP_KEYS = {"distance_travelled", "success", "collision", "collision_with", "off_road", "goal_reached",
             "timeout", "reward_terms", "clipped_actions"}


def _check(env: gym.Env) -> None:
    # Default arguments: the render-mode and close checks build further envs from env.spec while
    # this one is live; backend "auto" runs those on traci (tests/env/test_backends.py).
    check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_every_id(env_id):
    env = gym.make(env_id)
    try:
        _check(env)
        assert env.observation_space.shape == (66,)
    finally:
        env.close()


def test_check_env_generic_id_with_scenario_and_bev():
    env = gym.make("hiril/Drive-v0", scenario="s5", obs="bev")
    try:
        _check(env)
        assert env.observation_space.shape == (4, 64, 64) and env.observation_space.dtype == np.float32
    finally:
        env.close()


def test_render_rgb_array_and_double_close():
    env = gym.make("hiril/Drive-S0-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env_render_passive_checker(env.unwrapped)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    ego_pixels = np.all(img == np.array([0, 150, 255], np.uint8), axis=2).sum()
    assert ego_pixels > 50  # the ego is drawn
    env.close()
    env.close()  # closing twice is allowed


def test_bev_channels_show_road_and_vehicles(make_env):
    env = make_env("s0", obs="bev")
    obs, _ = env.reset(seed=0)
    road, marks, goal, veh = obs
    assert road[48, 32] == 1.0 and road[:, :3].sum() < road.size / 4  # ego on the road; grass at the sides
    assert marks.sum() > 0 and goal.sum() == 0  # goal line is 100 m away, beyond the 36 m view
    assert veh[48, 32] == pytest.approx(0.25 + 0.75 * env.scene().ego.speed / 10.0, abs=1e-6)
    ego_px = int((veh[40:56, 28:37] > 0).sum())
    assert (veh > 0).sum() > ego_px + 10  # other vehicles drawn besides the ego


def test_bad_actions(make_env):
    env = make_env("s1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0.0, np.inf]))
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(np.zeros(3))
    _, _, _, _, info = env.step(np.array([0.0, 0.5]))
    assert info["clipped_actions"] == 0
    _, _, _, _, info = env.step(np.array([3.0, -7.0]))
    assert info["clipped_actions"] == 1
    assert env.scene().ego.steer == pytest.approx(env.model.max_steer)  # clipped to +1
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    assert info["clipped_actions"] == 0  # counted per episode


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="obs must be one of"):
        DriveEnv("s0", obs="lidar")
    with pytest.raises(ValueError, match="render_mode"):
        DriveEnv("s0", render_mode="human")


def test_info_keys_and_reward_is_sum_of_terms(make_env):
    env = make_env("s0")
    obs, info = env.reset(seed=3)
    assert info["scenario"] == "s0" and info["seed"] == 3
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.array([0.0, 0.3]))
        assert STEP_KEYS <= set(info) and set(info["reward_terms"]) == set(TERMS)
        assert r == pytest.approx(sum(info["reward_terms"].values()))
        assert env.observation_space.contains(obs)
    assert info["distance_travelled"] > 5.0 and info["reward_terms"]["progress"] > 0


def test_time_limit_truncates(make_env):
    env = make_env("s1", time_limit_s=1.0)
    env.reset(seed=0)
    for k in range(1, 11):  # noqa: B007 - k is checked after the loop (it ran all 10 steps)
        _, _, term, trunc, info = env.step(np.array([0.0, -1.0]))
    assert (k, term, trunc, info["timeout"], info["success"]) == (10, False, True, True, False)


def test_leaving_the_road_ends_the_episode(make_env):
    env = make_env("s1")
    env.reset(seed=0)
    for _ in range(200):
        _, r, term, trunc, info = env.step(np.array([-1.0, 0.5]))  # hard right
        if term or trunc:
            break
    assert term and info["off_road"] and not info["collision"] and not info["success"]
    assert info["reward_terms"]["off_road"] == -30.0
    assert abs(env.scene().ego.d) > env.road.half_width


def test_scene_is_plain_serialisable_data(make_env):
    env = make_env("s0")
    env.reset(seed=0)
    env.step(np.array([0.0, 0.2]))
    scene = env.scene()
    d = scene.to_dict()
    text = json.dumps(d)  # only plain types
    back = Scene.from_dict(json.loads(text))
    assert back == scene
    assert len(scene.others) == 7 and scene.others[0].vclass == "passenger"
    assert scene.ego.lane_index == 1 and scene.road.num_lanes == 3 and len(scene.road.lane_centres) == 3
    assert scene.goal_distance == pytest.approx(scene.road.goal_s - scene.ego.distance_along_route)
    dists = [np.hypot(o.x - scene.ego.x, o.y - scene.ego.y) for o in scene.others]
    assert dists == sorted(dists)
    with pytest.raises(ValueError, match="not a Scene"):
        Scene.from_dict({"t": 0})


def test_import_registers_ids_without_libsumo():
    code = ("import sys, gymnasium, hiril; "
            "ids = [f'hiril/Drive-S{i}-v0' for i in range(6)] + ['hiril/Drive-v0']; "
            "assert all(i in gymnasium.registry for i in ids), 'ids missing'; "
            "assert 'libsumo' not in sys.modules, 'registration imported libsumo'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_bev_goal_channel_appears_near_goal(make_env):
    env = make_env("s1", obs="bev")
    obs, _ = env.reset(seed=0)
    assert obs[2].sum() == 0
    expert = ExpertDriver()
    for _ in range(200):  # the expert drives towards the goal
        obs, _, term, trunc, _ = env.step(expert.act(env.scene()))
        if env.scene().goal_distance < 20.0 or term or trunc:
            break
    assert env.scene().goal_distance < 20.0
    goal = obs[2]
    assert goal.sum() > 0 and goal[:48].sum() == goal.sum()  # only ahead of the ego (rows above it)
    assert np.all(obs[0][goal > 0] == 1.0)  # the goal region is on the road
