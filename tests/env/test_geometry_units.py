"""Pure-function units: road projection, box overlap, bicycle model, reward terms, obs layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hiril.env.collision import box_corners, boxes_overlap
from hiril.env.kinematics import VehicleModel, bicycle_step
from hiril.env.observation import EGO_FEATURES, LANE_ROLES, VEHICLE_FEATURES, EgoFrame, Traffic, kinematic_obs
from hiril.env.reward import TERMS, RewardConfig, reward_terms
from hiril.env.road import load_additional, load_road
from hiril.env.scenario import load_scenario


@pytest.fixture(scope="module")
def road():
    spec = load_scenario("s0")
    _, routes = load_additional(spec.additional)
    return load_road(spec.network, routes[spec.route])


def test_road_layout(road):
    assert road.num_lanes == 3 and road.lane_width == pytest.approx(3.2)
    assert road.length == pytest.approx(300.0, abs=0.5)
    assert [road.lane_of(road.lane_offset(i)) for i in range(3)] == [0, 1, 2]
    assert road.lane_offset(0) == pytest.approx(-3.2)  # lane 0 is the rightmost


@pytest.mark.parametrize("s, d", [(10.0, 0.0), (60.0, 2.5), (95.0, -4.0), (150.0, 1.0)])
def test_projection_inverts_point_at(road, s, d):
    x, y, _ = road.point_at(s, d)
    s2, d2, _ = road.project(x, y)
    assert s2 == pytest.approx(s, abs=0.02) and d2 == pytest.approx(d, abs=0.02)
    sv, dv = road.project_many(np.array([[x, y]]))
    assert sv[0] == pytest.approx(s, abs=0.02) and dv[0] == pytest.approx(d, abs=0.02)


def test_road_curves_left_then_right(road):
    i35, i118, i200 = (int(s / road.s[1]) for s in (35.0, 118.0, 200.0))
    assert road.heading[i35] == pytest.approx(0.0, abs=1e-3)
    assert road.heading[i118] == pytest.approx(math.pi / 4, abs=0.01)  # after the 45 deg left arc
    assert road.heading[i200] == pytest.approx(0.0, abs=0.01)


def _box(x, y, h, length=4.0, width=2.0):
    return box_corners(np.array([x]), np.array([y]), np.array([h]), np.array([length]), np.array([width]))


def test_box_corners_are_where_drawn():
    c = _box(1.0, 2.0, 0.0)[0]
    np.testing.assert_allclose(c, [[3, 1], [3, 3], [-1, 3], [-1, 1]])


@pytest.mark.parametrize(
    "other, overlap",
    [
        ((3.9, 0.0, 0.0), True),    # rear-end: 0.1 m longitudinal overlap
        ((4.1, 0.0, 0.0), False),   # 0.1 m gap
        ((0.0, 1.9, 0.0), True),    # side-swipe: 0.1 m lateral overlap
        ((0.0, 2.1, 0.0), False),
        ((3.3, 1.3, math.pi / 4), True),      # rotated corner poking in
        ((3.6, 2.6, math.pi / 4), False),     # inside both bounding circles but separated
    ],
)
def test_boxes_overlap_cases(other, overlap):
    ego = _box(0.0, 0.0, 0.0)[0]
    assert boxes_overlap(ego, _box(*other)).tolist() == [overlap]


def test_bicycle_straight_and_left_turn():
    m = VehicleModel()
    x, y, psi, v = bicycle_step(0.0, 0.0, 0.0, 5.0, 0.0, 1.0, 0.1, m)
    assert (x, y, psi, v) == pytest.approx((0.51, 0.0, 0.0, 5.1))
    _, y, psi, _ = bicycle_step(0.0, 0.0, 0.0, 5.0, 0.3, 0.0, 0.1, m)
    assert y > 0 and psi > 0  # positive steer turns left
    assert bicycle_step(0.0, 0.0, 0.0, 0.1, 0.0, -5.0, 0.1, m)[3] == 0.0  # no reversing
    assert m.accel_command(m.acceleration(-0.4)) == pytest.approx(-0.4)


def test_reward_terms_sum_and_values():
    cfg = RewardConfig()
    t = reward_terms(cfg, progress_m=0.5, lane_offset_m=0.8, lane_width_m=3.2, heading_error=0.1,
                     steer_change=0.2, dt=0.1, goal=True, collision=False, off_road=False)
    assert set(t) == set(TERMS)
    assert t["progress"] == pytest.approx(0.2)
    assert t["lane_keeping"] == pytest.approx(-0.1 * (1.0 * 0.25 + 2.0 * 0.01))
    assert t["lateral_stability"] == pytest.approx(-0.5 * 0.04)
    assert t["goal"] == 20.0 and t["collision"] == 0.0
    crash = reward_terms(cfg, 0.5, 0.0, 3.2, 0.0, 0.0, 0.1, goal=True, collision=True, off_road=False)
    assert crash["goal"] == 0.0 and crash["collision"] == -30.0
    with pytest.raises(ValueError, match="positive"):
        RewardConfig(collision_penalty=-1.0)


def test_kinematic_obs_ego_frame(road):
    ego = EgoFrame(x=20.0, y=0.0, heading=0.0, speed=5.0, steer=0.0, accel_cmd=0.0, s=20.0, d=0.0,
                   lane_offset=0.0, heading_error=0.0, goal_s=120.0)
    tr = Traffic(["a", "b"], [50.0, 26.0], [0.0, 3.2], [0.0, 0.0], [4.0, 5.0], [4.5, 7.1], [1.8, 2.4], [1, 2],
                 ["passenger", "truck"])
    obs = kinematic_obs(ego, tr, road, k_nearest=3, max_speed=10.0, max_steer=0.5, goal_distance=100.0)
    assert obs.shape == (EGO_FEATURES + 3 * VEHICLE_FEATURES,) and obs.dtype == np.float32
    assert obs[0] == pytest.approx(0.5) and obs[5] == pytest.approx(1.0)
    first = obs[EGO_FEATURES:EGO_FEATURES + VEHICLE_FEATURES]  # nearest = b, 6 m ahead, 3.2 m left
    np.testing.assert_allclose(first[:5], [1.0, 0.2, 3.2 / 30, 0.0, 0.0], atol=1e-6)
    assert obs[EGO_FEATURES + VEHICLE_FEATURES + 1] == pytest.approx(1.0)  # a: 30 m ahead
    assert not obs[EGO_FEATURES + 2 * VEHICLE_FEATURES:].any()  # third slot empty


def test_kinematic_obs_gaps_are_bumper_to_bumper_and_order_by_gap(road):
    ego = EgoFrame(x=20.0, y=0.0, heading=0.0, speed=5.0, steer=0.0, accel_cmd=0.0, s=20.0, d=0.0,
                   lane_offset=0.0, heading_error=0.0, goal_s=120.0)
    # a truck 6 m ahead and 3.2 m left; a bus 12 m ahead in the ego's lane; a sedan 9 m behind
    tr = Traffic(["t", "b", "s"], [26.0, 32.0, 11.0], [3.2, 0.0, 0.0], [0.0] * 3, [5.0, 4.0, 4.0],
                 [7.1, 12.0, 4.5], [2.4, 2.5, 1.8], [2, 1, 1], ["truck", "bus", "passenger"])
    obs = kinematic_obs(ego, tr, road, k_nearest=3, max_speed=10.0, max_steer=0.5, goal_distance=100.0, gaps=True)
    blocks = obs[EGO_FEATURES:].reshape(3, VEHICLE_FEATURES)
    # truck: 6 - 4.5/2 - 7.1/2 = 0.2 m ahead, 3.2 - 1.8/2 - 2.4/2 = 1.1 m left; bus: 12 - 2.25 - 6 = 3.75 m
    # ahead, laterally overlapping (0); sedan: 9 - 4.5 = 4.5 m behind. Nearest = smallest gap.
    np.testing.assert_allclose(blocks[:, 1] * 30, [0.2, 3.75, -4.5], atol=1e-5)
    np.testing.assert_allclose(blocks[:, 2] * 30, [1.1, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(blocks[:, 7] * 10, [7.1, 12.0, 4.5], atol=1e-5)
    centre = kinematic_obs(ego, tr, road, k_nearest=3, max_speed=10.0, max_steer=0.5, goal_distance=100.0)
    np.testing.assert_allclose(centre[EGO_FEATURES:].reshape(3, VEHICLE_FEATURES)[:, 1] * 30, [6.0, -9.0, 12.0],
                               atol=1e-5)  # centre offsets (gaps=False): the sedan before the bus


def test_kinematic_obs_lane_slots_put_each_vehicle_in_its_role_block(road):
    # ego in lane 1 (d = 0) at x = 20; lanes: 0 right (y = -3.2), 2 left (y = +3.2)
    ego = EgoFrame(x=20.0, y=0.0, heading=0.0, speed=5.0, steer=0.0, accel_cmd=0.0, s=20.0, d=0.0,
                   lane_offset=0.0, heading_error=0.0, goal_s=120.0)
    #            near left-ahead, far leader, near leader, left-behind, right-behind, right beside ahead
    xs = [26.0, 60.0, 35.0, 12.0, 14.0, 21.0]
    ys = [3.2, 0.0, 0.0, 3.2, -3.2, -3.2]
    lanes = [2, 1, 1, 2, 0, 0]
    n = len(xs)
    tr = Traffic([f"v{i}" for i in range(n)], xs, ys, [0.0] * n, [4.0] * n, [4.5] * n, [1.8] * n, lanes,
                 ["passenger"] * n)
    kw = dict(k_nearest=6, max_speed=10.0, max_steer=0.5, goal_distance=100.0, gaps=True)
    blocks = kinematic_obs(ego, tr, road, slots="lanes", **kw)[EGO_FEATURES:].reshape(6, VEHICLE_FEATURES)
    assert LANE_ROLES == ("ahead", "behind", "left ahead", "left behind", "right ahead", "right behind")
    # ahead: the nearer leader (35 m: gap 15 - 4.5 = 10.5), not the one at 60 m; nobody behind in lane 1
    np.testing.assert_allclose(blocks[:, 0], [1, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(blocks[:, 1] * 30, [10.5, 0.0, 1.5, -3.5, 0.0, -1.5], atol=1e-5)
    assert not blocks[1].any()  # an absent role reads exactly as an absent vehicle
    # ranked by gap ("nearest", the default) the same leader is the fourth block, behind three side vehicles
    ranked = kinematic_obs(ego, tr, road, **kw)[EGO_FEATURES:].reshape(6, VEHICLE_FEATURES)
    np.testing.assert_allclose(ranked[:, 1] * 30, [0.0, 1.5, -1.5, -3.5, 10.5, 35.5], atol=1e-5)
    # two lanes away is in no role: the ego in lane 0 (d = -3.2) sees nothing of lane 2
    ego0 = EgoFrame(x=20.0, y=-3.2, heading=0.0, speed=5.0, steer=0.0, accel_cmd=0.0, s=20.0, d=-3.2,
                    lane_offset=0.0, heading_error=0.0, goal_s=120.0)
    b0 = kinematic_obs(ego0, tr, road, slots="lanes", **kw)[EGO_FEATURES:].reshape(6, VEHICLE_FEATURES)
    assert b0[4:].sum() == 0  # no lane right of lane 0
    np.testing.assert_allclose(b0[:4, 0], [1, 1, 1, 0])  # lane 0 ahead (21 m), behind (14 m); lane 1 ahead
    np.testing.assert_allclose(b0[:3, 1] * 30, [0.0, -1.5, 10.5], atol=1e-5)


def test_env_lane_slots_show_s0_and_s3_leaders_in_the_same_block():
    """Ranked by gap, S0's leader sits behind its side neighbours (block 2 or 3) and S3's bus in
    an earlier block; with obs_slots="lanes" both are block 0."""
    from hiril.env import DriveEnv, EnvConfig

    with pytest.raises(ValueError, match="k_nearest=6"):
        EnvConfig(obs_slots="lanes", k_nearest=4)
    with pytest.raises(ValueError, match="obs_slots must be one of"):
        EnvConfig(obs_slots="role")
    ranked_block = {}
    for scen, leader in (("s0", "sedan_0"), ("s3", "bus_0")):
        for slots in ("lanes", "nearest"):
            env = DriveEnv(scen, config=EnvConfig(obs_slots=slots))
            try:
                obs, _ = env.reset(seed=3)
                sc = env.scene()
            finally:
                env.close()
            lead = next(v for v in sc.others if v.id == leader)
            assert lead.lane_index == sc.ego.lane_index
            blocks = obs[EGO_FEATURES:].reshape(6, VEHICLE_FEATURES)
            gap = math.hypot(lead.x - sc.ego.x, lead.y - sc.ego.y) - 0.5 * (lead.length + sc.ego.length)
            at = [j for j in range(6)
                  if blocks[j, 0] and abs(blocks[j, 1] * 30 - gap) < 0.3 and abs(blocks[j, 2]) < 0.01]
            if slots == "lanes":
                assert at[:1] == [0] and blocks[0, 7] * 10 == pytest.approx(lead.length)
            else:
                ranked_block[scen] = at[0]
    assert ranked_block["s0"] >= 2 and ranked_block["s3"] < ranked_block["s0"], ranked_block


def test_env_default_obs_uses_gaps_and_the_switch_restores_centre_offsets():
    from hiril.env import DriveEnv, EnvConfig

    for gaps in (True, False):
        env = DriveEnv("s0", config=EnvConfig(obs_gaps=gaps, obs_slots="nearest"))
        try:
            obs, _ = env.reset(seed=0)
            sc = env.scene()
        finally:
            env.close()
        nearest = obs[EGO_FEATURES:EGO_FEATURES + VEHICLE_FEATURES]
        ego = sc.ego
        dists = sorted(math.hypot(v.x - ego.x, v.y - ego.y) for v in sc.others)
        if gaps:
            assert math.hypot(nearest[1], nearest[2]) * 30 < dists[0] - 2.0  # at least the two half-lengths shorter
        else:
            assert math.hypot(nearest[1], nearest[2]) * 30 == pytest.approx(dists[0], abs=1e-3)
    assert EnvConfig().obs_gaps and EnvConfig().obs_slots == "lanes"
