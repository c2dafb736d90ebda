"""Forced collisions on real libsumo are detected within one step of the boxes overlapping."""

from __future__ import annotations

import numpy as np
import pytest

from hiril.env import EnvConfig
from hiril.env.collision import box_corners, boxes_overlap


def _overlapping(scene, vid: str) -> bool:
    e = scene.ego
    o = next(v for v in scene.others if v.id == vid)
    ego = box_corners(*(np.array([v]) for v in (e.x, e.y, e.heading, e.length, e.width)))[0]
    other = box_corners(*(np.array([v]) for v in (o.x, o.y, o.heading, o.length, o.width)))
    return bool(boxes_overlap(ego, other)[0])


def _drive_until_collision(env, action, other_id: str, max_steps: int = 100):
    """Steps until termination; returns (overlap-free steps before, final info, overlap at end)."""
    env.reset(seed=0)
    clear_steps = 0
    for _ in range(max_steps):
        _, r, term, trunc, info = env.step(np.asarray(action))
        overlap = _overlapping(env.scene(), other_id)
        if term or trunc:
            return clear_steps, info, overlap, r
        assert not overlap, "boxes overlap but no collision was reported this step"
        clear_steps += 1
    pytest.fail(f"no termination within {max_steps} steps")


PLACEMENTS = ["moveTo", "moveToXY"]


@pytest.mark.parametrize("placement", PLACEMENTS)
def test_forced_rear_end_is_detected(make_env, write_spec, base_spec, placement):
    spec = base_spec(ego={"s": 10.0, "lane": 1, "speed": 4.0},
                     traffic=[{"type": "truck", "lane": 1, "s": 30.0, "speed": 0.0}])
    env = make_env(str(write_spec(spec)), config=EnvConfig(ego_placement=placement))
    clear, info, overlap, r = _drive_until_collision(env, [0.0, 1.0], "truck_0")
    assert info["collision"] and info["collision_with"] == "truck_0" and not info["success"]
    assert overlap, "collision reported before the boxes touched"
    assert clear > 5 and info["reward_terms"]["collision"] == -30.0 and r < -25


@pytest.mark.parametrize("placement", PLACEMENTS)
def test_forced_side_swipe_is_detected(make_env, write_spec, base_spec, placement):
    spec = base_spec(ego={"s": 15.0, "lane": 1, "speed": 5.0},
                     traffic=[{"type": "sedan", "lane": 2, "s": 15.0, "speed": 5.0}])
    env = make_env(str(write_spec(spec)), config=EnvConfig(ego_placement=placement))
    clear, info, overlap, _ = _drive_until_collision(env, [0.4, 0.5], "sedan_0")
    assert info["collision"] and info["collision_with"] == "sedan_0"
    assert overlap and not info["off_road"]
    scene = env.scene()
    other = next(v for v in scene.others if v.id == "sedan_0")
    assert abs(other.s - scene.ego.distance_along_route) < 0.5 * (other.length + scene.ego.length)  # side by side


def test_no_collision_when_passing_with_lane_gap(make_env, write_spec, base_spec):
    spec = base_spec(ego={"s": 10.0, "lane": 1, "speed": 6.0},
                     traffic=[{"type": "sedan", "lane": 2, "s": 20.0, "speed": 3.0}])
    env = make_env(str(write_spec(spec)))
    env.reset(seed=0)
    for _ in range(40):  # straight section, ego overtakes one lane to the right of the sedan
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0]))
        assert not info["collision"]
        assert not (term or trunc)

