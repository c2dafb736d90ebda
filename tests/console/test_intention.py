"""The agent's intention (hiril.gate.intention): the rollout is the env's bicycle model driven by the
policy, the observation it rolls is the env's own, the traffic keeps its speed along its lane, and
computing it leaves the gate's random draws alone. Pure: synthetic roads, no SUMO, no network;
plus the Intention message's strict decoding."""

from __future__ import annotations

import math
from dataclasses import asdict

import msgspec
import numpy as np
import pytest

from hiril.checks import Reject
from hiril.env.kinematics import VehicleModel, bicycle_step
from hiril.env.observation import EgoFrame, Traffic, kinematic_obs
from hiril.gate.intention import (
    ALONGSIDE_SHARE,
    EnvLayout,
    IntentionModel,
    IntentionPlanner,
    du_indices,
    ego_from_obs,
    predict_traffic,
    road_from_info,
    traffic_from_obs,
)
from hiril.transport.codec import Decoder, Rejected, encode
from hiril.transport.messages import Intention

LANES, LANE_W, SPACING = 3, 3.2, 0.5
MODEL = VehicleModel()
ENV = {"obs": "kinematic", "k_nearest": 6, "obs_gaps": True, "obs_slots": "lanes", "step_length": 0.1,
       "vehicle": asdict(MODEL)}


def road_info(curve_radius: float | None = None, n: int = 600, start_s: float = 20.0, goal_s: float = 250.0) -> dict:
    """A RoadInfo dict: a straight centre line along +x, or an arc of ``curve_radius`` m bending left."""
    s = np.arange(n) * SPACING
    if curve_radius is None:
        centre = np.stack([s, np.zeros(n)], axis=1)
    else:
        a = s / curve_radius
        centre = np.stack([curve_radius * np.sin(a), curve_radius * (1 - np.cos(a))], axis=1)
    return {"centre": centre.tolist(), "centre_spacing": SPACING, "num_lanes": LANES, "lane_width": LANE_W,
            "goal_s": goal_s, "start_s": start_s}


def obs_at(model: IntentionModel, s: float, d: float, v: float, err: float = 0.0, traffic: Traffic | None = None,
           steer: float = 0.0, accel: float = 0.0) -> np.ndarray:
    """The env's observation of an ego at route coordinates (s, d) with heading error ``err``."""
    road, lay = model.road, model.lay
    x, y, _ = road.point_at(s, d)
    i = int(round(s / SPACING))
    psi = float(road.heading[i]) + err
    lane = road.lane_of(d)
    frame = EgoFrame(x, y, psi, v, steer * MODEL.max_steer, accel, s, d, d - road.lane_offset(lane), err,
                     model.goal_s)
    empty = Traffic([], [], [], [], [], [], [], [], [])
    return kinematic_obs(frame, traffic or empty, road, 6, MODEL.max_speed, MODEL.max_steer, model.goal_distance,
                         lay.gaps, MODEL.length, MODEL.width, lay.slots)


def straight() -> IntentionModel:
    return IntentionModel.from_scene(road_info(), ENV)


def test_zero_steer_zero_accel_drives_a_straight_line_of_speed_times_horizon() -> None:
    model = straight()
    v = 6.0
    obs = obs_at(model, s=50.0, d=model.road.lane_offset(1), v=v)
    r = model.roll(lambda o: np.zeros(2), obs, np.zeros(2), steps=20, every=1)
    assert r.end == "horizon" and len(r.xy) == 21
    assert r.xy[0] == pytest.approx([50.0, model.road.lane_offset(1)], abs=1e-4)  # starts at the ego
    assert np.allclose(r.xy[:, 1], r.xy[0, 1], atol=1e-9)  # no lateral motion
    assert r.xy[-1, 0] - r.xy[0, 0] == pytest.approx(v * 2.0, rel=1e-6)  # speed x 2 s
    assert np.allclose(np.diff(r.xy[:, 0]), v * 0.1)
    assert np.allclose(r.speed, v)


def test_the_path_follows_the_env_bicycle_model_with_the_policys_actions() -> None:
    model = straight()
    obs = obs_at(model, s=40.0, d=0.0, v=4.0)
    calls: list[np.ndarray] = []

    def policy(o: np.ndarray) -> np.ndarray:  # the action depends on what the policy sees: speed and offset
        calls.append(o)
        return np.array([0.3 - 0.2 * o[3], 0.5 - o[0]])

    r = model.roll(policy, obs, np.array([0.2, 0.4]), steps=12, every=1)
    x, y, psi, v = float(r.xy[0, 0]), float(r.xy[0, 1]), float(r.heading[0]), float(r.speed[0])
    assert (x, y, psi, v) == pytest.approx((40.0, 0.0, 0.0, 4.0), abs=1e-5)  # the state the observation encodes
    for k, (steer, accel) in enumerate(r.actions):
        x, y, psi, v = bicycle_step(x, y, psi, v, MODEL.steer_angle(steer), MODEL.acceleration(accel), 0.1, MODEL)
        assert r.xy[k + 1] == pytest.approx([x, y], abs=1e-9)
        assert r.heading[k + 1] == pytest.approx(psi) and r.speed[k + 1] == pytest.approx(v)
    assert r.actions[0] == pytest.approx([0.2, 0.4])  # the gate's proposal first
    assert len(calls) == 11  # then pi at every later point but the last
    # what the policy saw at point k is the env's observation of the rolled ego
    s3, d3, _ = model.road.project(*r.xy[3])
    want = obs_at(model, s3, d3, r.speed[3], err=r.heading[3], steer=r.actions[2][0], accel=r.actions[2][1])
    assert r.obs[3] == pytest.approx(want, abs=1e-5)
    assert r.xy[-1, 1] > 0.1  # steering left: the path bends left


def test_held_actions_between_decisions_and_du_points_only_where_the_policy_decided() -> None:
    model = straight()
    obs = obs_at(model, s=40.0, d=0.0, v=5.0)
    seen = []
    r = model.roll(lambda o: seen.append(1) or np.array([0.0, 0.1 * len(seen)]), obs, np.zeros(2), steps=20, every=4)
    assert len(seen) == 4 and r.decided == [0, 4, 8, 12, 16]
    for k0 in r.decided:  # the action is held for `every` steps
        assert np.allclose(r.actions[k0:k0 + 4], r.actions[k0])
    assert du_indices(r.decided, 4) == [4, 8, 12, 16]
    assert du_indices(r.decided, 2) == [4, 16] and du_indices(r.decided, 0) == []
    assert du_indices([0, 1, 2, 3, 4, 5, 6, 7, 8, 9], 4) == [1, 4, 6, 9]


def test_on_a_curve_the_zero_steer_path_leaves_the_lane_and_ends_off_the_road() -> None:
    model = IntentionModel.from_scene(road_info(curve_radius=40.0), ENV)
    obs = obs_at(model, s=60.0, d=model.road.lane_offset(2), v=10.0)  # leftmost lane, the road bends left
    ego = ego_from_obs(obs, model.road, model.lay, model.goal_s, model.goal_distance)
    x, y, _ = model.road.point_at(60.0, model.road.lane_offset(2))
    assert (ego.x, ego.y, ego.v) == pytest.approx((x, y, 10.0), abs=1e-4)  # the pose the observation encodes
    r = model.roll(lambda o: np.zeros(2), obs, np.zeros(2), steps=30, every=1)
    assert r.end == "off_road" and len(r.xy) < 31
    s_end, d_end, _ = model.road.project(*r.xy[-1])
    assert abs(d_end) > model.road.half_width  # it stops at the first point off the road


def test_the_goal_line_ends_the_path() -> None:
    model = straight()
    obs = obs_at(model, s=model.goal_s - 3.0, d=0.0, v=8.0)
    r = model.roll(lambda o: np.zeros(2), obs, np.zeros(2), steps=20, every=1)
    assert r.end == "goal" and len(r.xy) == 5  # 3 m at 0.8 m per step: the 4th step crosses


def test_traffic_is_read_back_from_the_observation_and_keeps_its_speed_along_its_lane() -> None:
    model = IntentionModel.from_scene(road_info(curve_radius=150.0), ENV)
    road = model.road
    cars = [(70.0, 1, 7.0), (45.0, 1, 8.0), (62.0, 2, 5.0)]  # (s, lane, speed): ahead, behind, left ahead
    xs, ys, hs = [], [], []
    for s, lane, _ in cars:
        x, y, h = road.point_at(s, road.lane_offset(lane))
        xs.append(x)
        ys.append(y)
        hs.append(h)
    tr = Traffic(["a", "b", "c"], xs, ys, hs, [c[2] for c in cars], [4.5, 12.0, 4.5], [1.8, 2.5, 1.8],
                 [c[1] for c in cars], ["passenger", "bus", "passenger"])
    obs = obs_at(model, s=55.0, d=road.lane_offset(1), v=6.0, traffic=tr)
    ego = ego_from_obs(obs, road, model.lay, model.goal_s, model.goal_distance)
    got = traffic_from_obs(obs, ego, road, model.lay)
    got_by_s = sorted(got, key=lambda v: v.s)
    for v, (s, lane, speed), length in zip(got_by_s, sorted(cars), [12.0, 4.5, 4.5]):  # by s: 45, 62, 70
        # centres from bumper gaps on a curve: the chord along the ego's heading, a few cm off the arc
        assert (v.s, v.lane, v.speed, v.length) == pytest.approx((s, lane, speed, length), abs=0.15)
    assert all(abs(v.d - road.lane_offset(v.lane)) < 0.05 for v in got)
    later = predict_traffic(got, road, 2.0)
    for i, v in enumerate(got):  # 2 s later: speed x 2 s further along the road, same lateral offset
        s2, d2, _ = road.project(later.x[i], later.y[i])
        assert s2 == pytest.approx(v.s + 2.0 * v.speed, abs=0.05) and d2 == pytest.approx(v.d, abs=0.02)


def test_the_rolled_observation_sees_a_slower_leader_come_nearer() -> None:
    model = straight()
    lane = model.road.lane_offset(1)
    leader = Traffic(["a"], [80.0], [lane], [0.0], [5.0], [4.5], [1.8], [1], ["passenger"])
    obs = obs_at(model, s=60.0, d=lane, v=9.0, traffic=leader)
    r = model.roll(lambda o: np.zeros(2), obs, np.zeros(2), steps=20, every=4)
    gaps = [r.obs[k][12 + 1] * 30.0 for k in r.decided]  # block 0: the leader in the ego's lane, bumper gap
    want = [20.0 - 4.5 - 4.0 * 0.1 * k for k in r.decided]  # closing at 9 - 5 = 4 m/s
    assert gaps == pytest.approx(want, abs=1e-3)
    assert [r.obs[k][12 + 3] * 10.0 for k in r.decided] == pytest.approx([-4.0] * 5, abs=1e-4)  # relative speed


def test_planner_scores_du_along_the_path_without_touching_the_agents_draws() -> None:
    from hiril.agents import make_agent

    model = straight()
    obs = obs_at(model, s=50.0, d=0.0, v=5.0)
    agent = make_agent("hiril", obs.shape, 2)
    before = (agent.rng_fast.bit_generator.state, agent.rng_act.bit_generator.state, agent.gen_act.get_state())
    planner = IntentionPlanner(agent, steps=20, every=4, du_points=4, seed=0)
    it = planner.plan("sim-0", 0, road_info(), ENV, obs, np.array([0.1, 0.2], np.float32), du_rl=0.7)
    assert it is not None and planner.du_rolled
    assert it.du_at == [0, 4, 8, 12, 16] and it.du[0] == 0.7 and all(d >= 0 and math.isfinite(d) for d in it.du)
    assert len(it.path) == 21 and it.dt == 0.1 and it.every == 4
    after = (agent.rng_fast.bit_generator.state, agent.rng_act.bit_generator.state, agent.gen_act.get_state())
    assert before[0] == after[0] and before[1] == after[1] and bool((before[2] == after[2]).all())
    # a worker whose env the intention cannot roll is refused with the reason, once per episode
    bev = {**ENV, "obs": "bev"}
    assert planner.plan("sim-1", 0, road_info(), bev, obs, np.zeros(2), 0.0) is None
    assert "kinematic" in planner.refused["sim-1"]
    # an agent without the critic mirror (td3): the whole path carries the gate's DU
    td3 = IntentionPlanner(make_agent("td3", obs.shape, 2), steps=10, every=2, du_points=4)
    got = td3.plan("sim-0", 0, road_info(), ENV, obs, np.zeros(2), du_rl=0.0)
    assert got is not None and got.du_at == [0] and not td3.du_rolled


@pytest.mark.parametrize("bad, what", [
    ({"obs": "kinematic"}, "env layout"),
    ({**ENV, "obs_slots": "lanes", "k_nearest": 4}, "k_nearest"),
    ({**ENV, "step_length": 0.0}, "unusable"),
])
def test_unusable_layouts_are_refused_with_the_reason(bad: dict, what: str) -> None:
    with pytest.raises(ValueError, match=what):
        EnvLayout.from_dict(bad)


def test_unusable_roads_are_refused() -> None:
    with pytest.raises(ValueError, match="RoadInfo"):
        road_from_info({"centre": [[0, 0]], "centre_spacing": 0.5, "num_lanes": 2, "lane_width": 3.2})
    with pytest.raises(ValueError, match="not a RoadInfo"):
        road_from_info({"centre": [[0, 0], [1, 0]]})
    with pytest.raises(ValueError, match="goal_s"):
        IntentionModel.from_scene({**road_info(), "goal_s": 10.0}, ENV)
    model = straight()
    with pytest.raises(ValueError, match="66 values"):
        model.roll(lambda o: np.zeros(2), np.zeros(12, np.float32), np.zeros(2), 5, 1)


def intention(**over: object) -> Intention:
    d = {"sender": "gate-0", "worker": "sim-0", "episode": 1, "step": 5, "dt": 0.1, "path": [[0.0, 0.0], [1.0, 0.1]],
         "du": [0.2, 0.3], "du_at": [0, 1], "tau": 0.1} | over
    return Intention(**d)  # type: ignore[arg-type]


def test_intention_message_round_trips() -> None:
    got = Decoder(Intention).decode(encode(intention(every=4, end="goal")))
    assert isinstance(got, Intention) and got.path == [[0.0, 0.0], [1.0, 0.1]] and got.end == "goal"


@pytest.mark.parametrize("over, reason", [
    ({"path": []}, Reject.OUT_OF_RANGE),
    ({"path": [[0.0, 0.0, 0.0]]}, Reject.OUT_OF_RANGE),
    ({"path": [[0.0, 0.0]] * 257, "du": [0.0], "du_at": [0]}, Reject.OUT_OF_RANGE),
    ({"path": [[0.0, float("nan")], [1.0, 0.0]]}, Reject.NON_FINITE),
    ({"du_at": [1, 0]}, Reject.OUT_OF_RANGE),
    ({"du_at": [0, 2]}, Reject.OUT_OF_RANGE),
    ({"du": [0.2]}, Reject.OUT_OF_RANGE),
    ({"du": [0.2, -0.1]}, Reject.OUT_OF_RANGE),
    ({"du": [0.2, float("inf")]}, Reject.NON_FINITE),
    ({"tau": float("nan")}, Reject.NON_FINITE),
    ({"dt": 0.0}, Reject.OUT_OF_RANGE),
    ({"every": 0}, Reject.OUT_OF_RANGE),
])
def test_bad_intentions_are_rejected_with_the_reason(over: dict, reason: Reject) -> None:
    got = Decoder(Intention).decode(msgspec.msgpack.encode(msgspec.structs.asdict(intention()) | over
                                                           | {"t": "intention"}))
    assert isinstance(got, Rejected) and got.reason is reason, got


class _Drives:
    """An agent stand-in whose greedy policy is one fixed action (what Lookahead.collides calls)."""

    def __init__(self, steer: float, accel: float) -> None:
        self.a = np.array([[steer, accel]], np.float32)

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        assert not explore  # the look-ahead rolls the greedy policy: no draw, no schedule step
        return self.a


def _stopped_leader(model: IntentionModel, lane: int, s: float = 80.0) -> Traffic:
    x, y, h = model.road.point_at(s, model.road.lane_offset(lane))
    return Traffic(["a"], [x], [y], [h], [0.0], [4.5], [1.8], [lane], ["passenger"])


def test_the_lookahead_predicts_driving_into_a_stopped_leader_and_not_braking_before_it() -> None:
    from hiril.gate.intention import Lookahead

    model = straight()
    lane = model.road.lane_offset(1)
    obs = obs_at(model, s=60.0, d=lane, v=9.0, traffic=_stopped_leader(model, 1))  # bumper gap 15.5 m
    # at >= 9 m/s the ego covers 18 m in 2 s: into the leader; braking at 5 m/s^2 it stops in 8.1 m
    assert Lookahead(_Drives(0.0, 1.0), steps=20, every=5).collides(model, obs, np.array([0.0, 1.0]))
    assert not Lookahead(_Drives(0.0, -1.0), steps=20, every=5).collides(model, obs, np.array([0.0, -1.0]))
    assert not Lookahead(_Drives(0.0, 1.0), steps=10, every=5).collides(model, obs, np.array([0.0, 1.0]))  # 1 s: short
    # the first action is the gate's proposal, the greedy policy's from the next decision on
    assert Lookahead(_Drives(0.0, 1.0), steps=20, every=10).collides(model, obs, np.array([0.0, -0.2]))
    other = obs_at(model, s=60.0, d=lane, v=9.0, traffic=_stopped_leader(model, 2))  # in the next lane
    assert not Lookahead(_Drives(0.0, 1.0), steps=20, every=5).collides(model, other, np.array([0.0, 1.0]))
    r = model.roll(lambda o: np.array([0.0, 1.0]), obs, np.array([0.0, 1.0]), steps=20, every=5, collisions=True)
    assert r.end == "collision" and 14.0 < r.xy[-1, 0] - r.xy[0, 0] < 16.0  # stopped where the bumpers met
    assert model.roll(lambda o: np.array([0.0, 1.0]), obs, np.array([0.0, 1.0]), steps=20, every=5).end == "horizon"


def test_the_gate_gives_a_step_to_the_operator_when_the_lookahead_predicts_a_collision() -> None:
    from hiril.agents import make_agent
    from hiril.gate.decision import Gate
    from hiril.gate.intervention import InterventionConfig

    model = straight()
    lane = model.road.lane_offset(1)
    danger = obs_at(model, s=60.0, d=lane, v=9.0, traffic=_stopped_leader(model, 1, s=71.0))  # bumper gap 6.5 m
    free = obs_at(model, s=60.0, d=lane, v=9.0)
    agent = make_agent("hiril", danger.shape, 2)
    never = dict(threshold="fixed", tau_risk=1e9)  # DU never crosses tau: only the look-ahead can take over
    gate = Gate(agent, InterventionConfig(**never, lookahead_steps=20, lookahead_gain=np.inf), has_operator=True)
    obs = np.stack([danger, free, danger])
    d = gate.propose(obs, explore=False, holding=np.array([False, False, True]), models=[model, model, model])
    # the young policy barely brakes or steers (|a| ~ 0.1): into the stopped leader in row 0 within
    # the second; row 1's lane is free; row 2 is held by a running takeover (not looked ahead)
    assert d.ahead is not None and d.ahead.tolist() == [True, False, False]
    assert d.delta.tolist() == [True, False, True]
    assert gate.propose(obs, explore=False, models=[None, None, None]).delta.tolist() == [False] * 3  # no model
    off = Gate(agent, InterventionConfig(**never, lookahead_steps=0), has_operator=True).propose(
        obs, explore=False, models=[model] * 3)
    assert off.ahead is None and not off.delta.any()  # lookahead_steps 0: Eq. (23) on DU alone
    # A finite gain (the default) multiplies the score of a predicted collision: Eq. (23) on gain x DU, so
    # the step goes to the operator only where gain x DU > tau (the budget still sets how many)
    du = float(gate.propose(danger[None], explore=False).du_rl[0])
    gain = InterventionConfig().lookahead_gain
    for tau, want in ((0.5 * gain * du, True), (2.0 * gain * du, False)):
        g = Gate(agent, InterventionConfig(threshold="fixed", tau_risk=tau, lookahead_steps=20), has_operator=True)
        assert tau > du and g.propose(danger[None], explore=False, models=[model]).delta.tolist() == [want]
    for algo in ("td3", "iarl"):
        with pytest.raises(ValueError, match="lookahead-steps"):
            Gate(make_agent(algo, danger.shape, 2), InterventionConfig(lookahead_steps=20), has_operator=True)
    with pytest.raises(ValueError, match="lookahead_every"):
        InterventionConfig(lookahead_steps=3, lookahead_every=5)
    with pytest.raises(ValueError, match="lookahead_gain"):
        InterventionConfig(lookahead_gain=0.5)


def test_a_worker_whose_observation_cannot_be_rolled_is_not_looked_ahead_and_the_gate_goes_on(caplog) -> None:
    """A gate serves whatever workers join: one driving a city route (94 entries, signals and junctions the
    rollout cannot rebuild) against an episode model of the paper's layout must not fail the gate's
    step. The look-ahead leaves that episode to Eq. (23) alone and says so once, not again for the
    next episode like it (a gate under the default --lookahead-steps auto cannot tell city workers)."""
    from hiril.agents import make_agent
    from hiril.gate.decision import Gate
    from hiril.gate.intervention import InterventionConfig

    model = straight()
    city = np.zeros(94, np.float32)
    city[:66] = obs_at(model, s=60.0, d=model.road.lane_offset(1), v=9.0, traffic=_stopped_leader(model, 1, s=71.0))
    always = InterventionConfig(threshold="fixed", tau_risk=1e9, lookahead_steps=20, lookahead_gain=np.inf)
    gate = Gate(make_agent("hiril", city.shape, 2), always, has_operator=True)
    nxt = straight()  # the worker's next episode
    with caplog.at_level("WARNING", logger="hiril.gate.intention"):
        for m in (model, model, model, nxt, nxt):
            d = gate.propose(city[None], explore=False, models=[m])
            assert d.ahead is not None and d.ahead.tolist() == [False] and d.delta.tolist() == [False]
    assert model.unrollable is not None and "66 values" in model.unrollable and nxt.unrollable is not None
    said = [r.getMessage() for r in caplog.records if "no look-ahead" in r.getMessage()]
    assert len(said) == 1 and "cannot be rolled" in said[0] and "Eq. (23)" in said[0]


def test_a_vehicle_alongside_stays_in_its_block_of_the_rolled_observation() -> None:
    """A bumper gap of 0 along the road (bodies side by side) says nothing of the sign of the centres'
    offset, but its "lanes" block does ("left behind" here): the rolled observation must keep it
    there, or the policy sees it move to "left ahead" and acts on a scene that did not change."""
    model = straight()
    road = model.road
    x, y, h = road.point_at(59.9, road.lane_offset(2))  # 10 cm behind the ego's centre, in the lane to the left
    side = Traffic(["a"], [x], [y], [h], [6.0], [4.5], [1.8], [2], ["passenger"])
    obs = obs_at(model, s=60.0, d=road.lane_offset(1), v=6.0, traffic=side)
    block = lambda o, j: o[12 + 9 * j:21 + 9 * j]  # noqa: E731
    assert block(obs, 3)[0] == 1.0 and block(obs, 3)[1] == 0.0 and block(obs, 2)[0] == 0.0  # left behind, gap 0
    r = model.roll(lambda o: np.zeros(2), obs, np.zeros(2), steps=10, every=5)  # the same speed as the ego
    assert block(r.obs[5], 3)[0] == 1.0 and block(r.obs[5], 2)[0] == 0.0


def test_a_vehicle_alongside_is_put_mid_overlap_so_a_small_speed_difference_keeps_its_block() -> None:
    """Where alongside it is the zero gap does not say; put at the ego's centre, the first centimetres
    of relative motion flipped it to the other block of its lane and a trained policy, never shown
    that layout, swerved into it in the rollout (82% of its greedy steps raised a false alarm on S0,
    docs/results/s0-lookahead). Put half-way to where the bodies part (ALONGSIDE_SHARE), it keeps its
    block over a 2 s look-ahead while it gains less than that on the ego."""
    model = straight()
    road = model.road
    x, y, h = road.point_at(59.9, road.lane_offset(2))  # 10 cm behind the ego's centre, in the lane to the left
    side = Traffic(["a"], [x], [y], [h], [6.5], [4.5], [1.8], [2], ["passenger"])  # 0.5 m/s faster
    obs = obs_at(model, s=60.0, d=road.lane_offset(1), v=6.0, traffic=side)
    ego = ego_from_obs(obs, road, model.lay, model.goal_s, model.goal_distance, model.headings)
    (veh,) = traffic_from_obs(obs, ego, road, model.lay, model.headings)
    overlap = 0.5 * (model.lay.vehicle.length + 4.5)  # centre offsets at which the bodies overlap along the road
    assert veh.s - ego.s == pytest.approx(-ALONGSIDE_SHARE * overlap, abs=0.05) and veh.lane == 2
    block = lambda o, j: o[12 + 9 * j:21 + 9 * j]  # noqa: E731
    r = model.roll(lambda o: np.zeros(2), obs, np.zeros(2), steps=20, every=5, collisions=True)  # the ego keeps 6 m/s
    assert r.end == "horizon"  # side by side in their own lanes: nothing to predict
    for k in (5, 10, 15):
        assert block(r.obs[k], 3)[0] == 1.0 and block(r.obs[k], 2)[0] == 0.0, k  # still "left behind"


def test_the_lookahead_says_once_per_worker_why_it_cannot_roll_it(caplog: pytest.LogCaptureFixture) -> None:
    from hiril.gate.intention import Lookahead

    la = Lookahead(_Drives(0.0, 0.0), steps=10, every=5)
    bev = {**ENV, "obs": "bev"}
    with caplog.at_level("WARNING", logger="hiril.gate.intention"):
        assert la.model("sim-1", 0, road_info(), bev) is None and la.model("sim-1", 0, road_info(), bev) is None
        assert la.model("sim-1", 1, road_info(), bev) is None
        assert la.model("sim-2", 0, road_info(), ENV) is not None
    said = [r.getMessage() for r in caplog.records if "no look-ahead" in r.getMessage()]
    assert len(said) == 1 and "'sim-1'" in said[0] and "episode 0" in said[0] and "kinematic" in said[0]
    assert "kinematic" in la.refused["sim-1"] and "sim-2" not in la.refused


# -- the look-ahead's IDM traffic (--lookahead-traffic idm) --------------------------------------

def test_under_idm_a_faster_follower_brakes_for_the_rolled_ego_where_constant_velocity_rear_ends_it() -> None:
    """Constant velocity drives a faster car behind the ego through it (a collision the ego cannot
    cause or avoid by braking: a false look-ahead alarm); SUMO's IDM follower brakes for it."""
    from hiril.gate.intention import Lookahead

    model = straight()
    lane, road = model.road.lane_offset(1), model.road
    x, y, h = road.point_at(50.0, lane)  # centre 10 m behind the ego's: bumper gap 5.5 m
    behind = Traffic(["f"], [x], [y], [h], [6.0], [4.5], [1.8], [1], ["passenger"])
    obs = obs_at(model, s=60.0, d=lane, v=3.0, traffic=behind)  # the ego drives 3 m/s, the follower 6
    keeps = np.array([0.0, 0.0])
    assert Lookahead(_Drives(0.0, 0.0), steps=20, every=5).collides(model, obs, keeps)  # 3 m/s closing: 2 s
    assert not Lookahead(_Drives(0.0, 0.0), steps=20, every=5, traffic="idm").collides(model, obs, keeps)
    r = model.roll(lambda o: keeps, obs, keeps, steps=20, every=5, collisions=True, traffic_model="idm")
    assert r.end == "horizon"
    block = lambda o, j: o[12 + 9 * j:21 + 9 * j]  # noqa: E731 - "same lane, behind" is block 1
    gap_0, gap_end = block(obs, 1)[1] * 30.0, block(r.obs[15], 1)[1] * 30.0
    assert gap_0 == pytest.approx(-5.5, abs=0.01) and -5.5 < gap_end < -0.5  # it closed in, then braked


def test_under_idm_a_car_behind_a_slow_leader_closes_up_and_slows() -> None:
    """A car 20 m behind a slow bus in the next lane: constant velocity drives it into the bus, IDM
    slows it behind the bus (its vType's parameters, told apart by size: a 12 m vehicle is a bus)."""
    from hiril.gate.intention import IdmTraffic, Vehicle

    road = straight().road
    d = road.lane_offset(2)
    car = Vehicle(s=80.0, d=d, err=0.0, speed=6.0, length=4.5, width=1.8, lane=2)
    bus = Vehicle(s=108.25, d=d, err=0.0, speed=2.0, length=12.0, width=2.5, lane=2)  # bumper gap 20 m
    idm = IdmTraffic([car, bus], road, 0.1, MODEL.length)
    assert [p.vtype for p in idm.params] == ["sedan", "bus"]
    lane_0 = road.lane_offset(0)
    for k in range(1, 61):  # 6 s; the ego, far behind in lane 0, leads no one
        tr = idm(0.1 * k, 10.0, lane_0, 5.0)
    cv = predict_traffic([car, bus], road, 6.0)
    assert cv.x[1] - cv.x[0] - 0.5 * (4.5 + 12.0) < -3.0  # constant velocity: the car 4 m into the bus
    gap = tr.x[1] - tr.x[0] - 0.5 * (4.5 + 12.0)
    assert 2.0 < gap < 20.0 and tr.speed[0] < 5.5  # IDM: behind it (bus minGap 2.5 m), slowed from 6 m/s
    assert 3.5 < tr.speed[1] <= 4.5  # the bus accelerates (0.8 m/s^2) toward its vType's 4.5 m/s
    assert idm(6.0, 10.0, lane_0, 5.0) is tr  # the same t again: the same Traffic
    with pytest.raises(ValueError, match="forward only"):
        idm(1.0, 10.0, lane_0, 5.0)


def test_idm_traffic_predicts_sumos_traffic_2_s_ahead_better_than_constant_velocity() -> None:
    """Real SUMO (S0, libsumo): from the scene at step 5, roll every vehicle 20 steps by IDM (with the
    ego's true path) and by constant velocity, and compare with where SUMO has them then. S0's sedans
    start at 3-5 m/s and accelerate toward their vType's 6 m/s, which constant velocity misses."""
    from hiril.env import DriveEnv
    from hiril.gate.intention import IdmTraffic, Vehicle

    env = DriveEnv("s0")
    try:
        env.reset(seed=3)
        road_info0 = env.scene().to_dict()["road"]
        model = IntentionModel.from_scene(road_info0, ENV)
        road = model.road
        hold = np.array([0.0, 0.0], np.float32)
        for _ in range(5):
            env.step(hold)
        sc = env.scene()
        start = {v.id: v for v in sc.others}
        vehicles = [Vehicle(s=v.s, d=v.d, err=0.0, speed=v.speed, length=v.length, width=v.width, lane=v.lane_index)
                    for v in start.values()]
        idm = IdmTraffic(vehicles, road, env.cfg.step_length, sc.ego.length)
        for k in range(1, 21):
            env.step(hold)
            e = env.scene().ego
            pred = idm(k * env.cfg.step_length, e.distance_along_route, e.d, e.speed)
        end = {v.id: v for v in env.scene().others}
    finally:
        env.close()
    cv = predict_traffic(vehicles, road, 20 * 0.1)
    ids = [i for i in start if i in end]
    assert len(ids) >= 5
    err_idm = [math.hypot(pred.x[n] - end[i].x, pred.y[n] - end[i].y) for n, i in enumerate(start) if i in end]
    err_cv = [math.hypot(cv.x[n] - end[i].x, cv.y[n] - end[i].y) for n, i in enumerate(start) if i in end]
    assert max(err_idm) < 0.5, err_idm  # m, after 2 s
    assert np.mean(err_idm) < 0.5 * np.mean(err_cv), (err_idm, err_cv)


def test_the_traffic_vtypes_are_read_from_the_file_sumo_is_given_and_a_bad_one_is_refused(tmp_path) -> None:
    from hiril.env.vtypes import VTYPES_FILE, nearest_type, traffic_vtypes

    t = traffic_vtypes()
    assert set(t) == {"sedan", "truck", "bus", "motorcycle"}
    assert (t["sedan"].accel, t["sedan"].decel, t["sedan"].tau, t["sedan"].max_speed) == (1.5, 3.0, 1.0, 6.0)
    assert nearest_type(12.0, 2.5).vtype == "bus" and nearest_type(2.2, 0.9).vtype == "motorcycle"
    assert nearest_type(7.0, 2.4).vtype == "truck" and nearest_type(4.4, 1.8).vtype == "sedan"
    bad = tmp_path / "vtypes.add.xml"
    bad.write_text(VTYPES_FILE.read_text().replace('tau="1.5"', 'tau="x"', 1))
    with pytest.raises(ValueError, match=r"vType 'truck' needs tau > 0.*'x'"):
        traffic_vtypes(bad)


def test_lookahead_traffic_is_checked_where_it_is_set() -> None:
    from hiril.gate.intention import Lookahead
    from hiril.gate.intervention import InterventionConfig

    with pytest.raises(ValueError, match="lookahead_traffic must be 'constant' or 'idm'"):
        InterventionConfig(lookahead_steps=20, lookahead_traffic="sumo")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="traffic model"):
        Lookahead(_Drives(0.0, 0.0), steps=20, every=5, traffic="sumo")
    with pytest.raises(ValueError, match="traffic_model"):
        straight().roll(lambda o: np.zeros(2), obs_at(straight(), 60.0, 0.0, 5.0), np.zeros(2), 5, 5,
                        traffic_model="sumo")
