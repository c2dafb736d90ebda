"""The compiled intention (hiril.gate.compiled): the same rollout, observations and DU as the Python and
NumPy functions it mirrors, on real SUMO states and on synthetic traffic that exercises every branch
of the observation; the planner uses it by default and falls back to Python where asked or where numba
is missing; and a real plan runs the machine code compiled at start-up, not a new compile."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_intention import ENV, LANE_W, MODEL, obs_at, road_info, straight

from hiril.env.observation import EgoFrame, Traffic, kinematic_obs
from hiril.gate import compiled
from hiril.gate.intention import IntentionModel, IntentionPlanner, fast_du_scorer
from hiril.risk import DUMode, du_numpy

pytestmark = pytest.mark.skipif(not compiled.AVAILABLE, reason="numba is not installed")



@pytest.fixture(scope="module")
def sumo_states() -> list[tuple[IntentionModel, np.ndarray]]:
    """Observations along two real episodes (S0's dense traffic, S3's slow bus), driven by a
    wavering policy so that the ego changes lanes, closes on vehicles and lets them pass."""
    from hiril.env import DriveEnv

    out = []
    for scenario, seed in (("s0", 3), ("s3", 1)):
        env = DriveEnv(scenario)
        try:
            obs, _ = env.reset(seed=seed)
            model = IntentionModel.from_scene(env.scene().to_dict()["road"], env.layout())
            rng = np.random.default_rng(seed)
            for k in range(80):
                act = np.array([0.4 * math.sin(k / 7.0) + rng.normal(0, 0.1), rng.uniform(-0.6, 1.0)], np.float32)
                obs, _, term, trunc, _ = env.step(act)
                out.append((model, obs.copy()))
                if term or trunc:
                    break
        finally:
            env.close()
    return out


def agent_for(obs: np.ndarray, du_mode: str = "dual", **biqn):
    """A fresh HiRIL agent (the paper's sizes) for observations like ``obs``."""
    from hiril.agents import make_agent
    from hiril.agents.hiril import HiRILConfig
    from hiril.nets.critic import BIQNConfig

    return make_agent("hiril", obs.shape, 2, HiRILConfig(biqn=BIQNConfig(**biqn), du_mode=du_mode))


def test_up_to_the_first_decision_the_compiled_path_is_the_python_path_bit_for_bit(sumo_states) -> None:
    """every = steps: a_RL held for the whole 2 s, no network in the loop, so nothing is reassociated."""
    fast = agent_for(sumo_states[0][1]).fast_policy(1)
    ends = set()
    for model, obs in sumo_states:
        for a0 in ([0.0, 0.0], [0.6, 1.0], [-1.0, -1.0]):
            py = model.roll(lambda o: pytest.fail("no decision after k = 0"), obs, np.array(a0), 20, 20)
            jit = model.roll_compiled(fast, obs, np.array(a0), 20, 20)
            ends.add(py.end)
            assert jit.end == py.end
            assert np.array_equal(jit.xy, py.xy) and np.array_equal(jit.heading, py.heading)
            assert np.array_equal(jit.speed, py.speed) and np.array_equal(jit.actions, py.actions)
    assert {"horizon", "off_road"} <= ends  # both ends were met


def test_with_the_policy_deciding_the_compiled_rollout_is_the_python_rollout(sumo_states) -> None:
    """The actor re-chosen every 5 (the gate's default) and every step: the same ends and decided
    points, observations and paths to float32 rounding of the actor's sums."""
    fast = agent_for(sumo_states[0][1]).fast_policy(1)
    actor = lambda o: fast.actor(o[None])[0]  # noqa: E731 - the mirror the Python rollout calls
    worst_xy = worst_obs = 0.0
    for model, obs in sumo_states:
        for every in (1, 5):
            py = model.roll(actor, obs, np.array([0.1, 0.3]), 20, every)
            jit = model.roll_compiled(fast, obs, np.array([0.1, 0.3]), 20, every)
            assert jit.end == py.end and jit.decided == py.decided
            worst_xy = max(worst_xy, float(np.abs(jit.xy - py.xy).max()))
            worst_obs = max(worst_obs, max(float(np.abs(jit.obs[k] - py.obs[k]).max()) for k in py.obs))
            assert np.allclose(jit.actions, py.actions, atol=1e-5)
    assert worst_xy < 1e-4 and worst_obs < 1e-4, (worst_xy, worst_obs)


@pytest.mark.parametrize("gaps, slots", [(True, "lanes"), (False, "lanes"), (True, "nearest"), (False, "nearest")])
def test_the_compiled_observation_is_the_envs_kinematic_obs(gaps: bool, slots: str) -> None:
    """hiril.env.observation.kinematic_obs against compiled._observe on random egos among random
    traffic: ahead, behind, alongside, two lanes away, more vehicles than blocks."""
    k = 6 if slots == "lanes" else 4
    model = IntentionModel.from_scene(road_info(curve_radius=150.0), {**ENV, "obs_gaps": gaps, "obs_slots": slots,
                                                                       "k_nearest": k})
    road = model.road
    pts, heading = np.array(road.points, np.float64), np.array(road.heading, np.float64)
    rng = np.random.default_rng(0)
    for case in range(300):
        s = rng.uniform(30.0, 200.0)
        d = rng.uniform(-4.0, 4.0)
        err, v = rng.uniform(-0.3, 0.3), rng.uniform(0.0, 10.0)
        x, y, _ = road.point_at(s, d)
        idx = int(round(s / road.s[1]))
        psi = float(road.heading[idx]) + err
        steer, accel = rng.uniform(-0.5, 0.5), rng.uniform(-1, 1)
        m = int(rng.integers(0, 9))
        veh = np.stack([s + rng.uniform(-25, 25, m), road.lane_offset(0) + LANE_W * rng.integers(0, 3, m)
                        + rng.uniform(-0.5, 0.5, m), rng.uniform(-0.1, 0.1, m), rng.uniform(0, 9, m),
                        rng.choice([4.5, 12.0, 7.5], m), rng.choice([1.8, 2.5], m), np.zeros(m)], axis=1)
        veh[:, 6] = [road.lane_of(dv) for dv in veh[:, 1]]
        t = 0.1 * int(rng.integers(0, 20))
        # the Python side: predict_traffic's placement at t, then the env's observation
        xs, ys, hs = [], [], []
        for vs, vd, ve, sp in veh[:, :4]:
            sv = vs + sp * math.cos(ve) * t
            i = min(max(int(round(sv / road.s[1])), 0), len(road.s) - 1)
            cx, cy, tx, ty = road.points[i]
            ds = sv - i * float(road.s[1])
            xs.append(cx + ds * tx - vd * ty)
            ys.append(cy + ds * ty + vd * tx)
            hs.append(float(road.heading[i]) + ve)
        traffic = Traffic([str(j) for j in range(m)], xs, ys, hs, list(veh[:, 3]), list(veh[:, 4]), list(veh[:, 5]),
                          [int(v) for v in veh[:, 6]], ["passenger"] * m)
        lane_off = d - road.lane_offset(road.lane_of(d))
        err_w = (psi - float(road.heading[idx]) + math.pi) % (2 * math.pi) - math.pi
        frame = EgoFrame(x, y, psi, v, steer * MODEL.max_steer, accel, s, d, lane_off, err_w, model.goal_s)
        want = kinematic_obs(frame, traffic, road, k, MODEL.max_speed, MODEL.max_steer, model.goal_distance, gaps,
                             MODEL.length, MODEL.width, slots)
        got = np.empty_like(want)
        compiled._observe(got, x, y, psi, v, steer * MODEL.max_steer, accel, s, d, idx, t, veh, pts, heading,
                          float(road.s[1]), road.half_width, road.lane_width, road.num_lanes, k, gaps,
                          slots == "lanes", MODEL.length, MODEL.width, MODEL.max_speed, MODEL.max_steer,
                          model.goal_s, model.goal_distance)
        assert np.array_equal(got, want), (case, np.flatnonzero(got != want))



@pytest.mark.parametrize("mode", list(DUMode))
def test_the_compiled_du_is_the_numpy_du_for_the_same_draws(mode: DUMode) -> None:
    model = straight()
    obs = np.stack([obs_at(model, s=50.0 + 10 * i, d=0.5 * i, v=2.0 + i) for i in range(4)])
    act = np.array([[0.1, 0.2], [-0.5, 1.0], [0.0, -1.0], [0.9, 0.0]], np.float32)
    agent = agent_for(obs[0], mode.value)
    f = agent.fast_policy(len(obs))
    for seed in range(5):
        rng = np.random.default_rng(seed)
        taus = rng.random(8, dtype=np.float32)
        state = rng.bit_generator.state
        draws = f.bayes_samples(8, rng)
        want = np.maximum(du_numpy(f.critic_z(obs, act, taus, draws).astype(np.float64), mode, 0.0), 0.0)
        rng.bit_generator.state = state  # the same draws, as eps
        got = compiled.du(obs, act, taus, *f.du_layers(), f.bayes_eps(8, rng)[-1], compiled.DU_MODES.index(mode.value),
                          0.0)
        assert got == pytest.approx(want, rel=1e-4, abs=1e-9)
    # the scorer gives the same DU with the same generator, compiled or not
    s_py, s_jit = (fast_du_scorer(agent, np.random.default_rng(7), c) for c in (False, True))
    assert s_jit(obs, act) == pytest.approx(s_py(obs, act), rel=1e-4, abs=1e-9)


def test_a_critic_the_kernel_does_not_compute_is_scored_in_numpy() -> None:
    """Two Bayesian layers: no compiled DU for it (du_layers None), and the scorer still works."""
    obs = obs_at(straight(), s=50.0, d=0.0, v=5.0)
    agent = agent_for(obs, bayesian_layers=2)
    assert agent.fast_policy(1).du_layers() is None
    du = fast_du_scorer(agent, np.random.default_rng(0), True)(obs[None], np.zeros((1, 2), np.float32))
    want = fast_du_scorer(agent, np.random.default_rng(0), False)(obs[None], np.zeros((1, 2), np.float32))
    assert du.shape == (1,) and np.array_equal(du, want)


def test_the_planner_runs_compiled_by_default_and_in_python_where_asked_or_without_numba(monkeypatch) -> None:
    model = straight()
    obs = obs_at(model, s=50.0, d=0.0, v=5.0)
    agent = agent_for(obs)
    jit = IntentionPlanner(agent, steps=20, every=5, du_points=3, seed=0)
    py = IntentionPlanner(agent, steps=20, every=5, du_points=3, seed=0, compiled=False)
    monkeypatch.setattr(compiled, "AVAILABLE", False)
    missing = IntentionPlanner(agent, steps=20, every=5, du_points=3, seed=0)
    assert jit.compiled and not py.compiled and not missing.compiled
    a, b = (p.plan("sim-0", 0, road_info(), ENV, obs, np.array([0.1, 0.2], np.float32), 0.3) for p in (jit, py))
    assert a is not None and b is not None and a.end == b.end and a.du_at == b.du_at
    assert np.allclose(a.path, b.path, atol=2e-3)  # paths are sent rounded to the mm
    assert a.du == pytest.approx(b.du, rel=1e-4, abs=1e-9)


def test_a_real_plan_runs_the_code_compiled_at_start_up_not_a_new_compile(sumo_states) -> None:
    """The gate compiles at start-up (warm_up); a plan that passed other argument types would compile
    again in the middle of serving workers (seconds)."""
    model, obs = sumo_states[5]
    agent = agent_for(obs)
    planner = IntentionPlanner(agent, steps=20, every=5, du_points=3, seed=0)  # warms up for this agent
    before = (list(compiled.roll.signatures), list(compiled.du.signatures))
    road = {"centre": model.road.centre.tolist(), "centre_spacing": float(model.road.s[1]),
            "num_lanes": model.road.num_lanes, "lane_width": model.road.lane_width, "goal_s": model.goal_s,
            "start_s": model.goal_s - model.goal_distance}
    env = {"obs": "kinematic", "k_nearest": model.lay.k_nearest, "obs_gaps": model.lay.gaps,
           "obs_slots": model.lay.slots, "step_length": model.lay.step_length,
           "vehicle": {f: getattr(model.lay.vehicle, f) for f in model.lay.vehicle.__dataclass_fields__}}
    it = planner.plan("sim-0", 0, road, env, obs, np.array([0.0, 0.5], np.float32), 0.1)
    assert it is not None and len(it.du) == 4
    assert (list(compiled.roll.signatures), list(compiled.du.signatures)) == before


def test_the_compiled_du_points_are_the_python_ones() -> None:
    from hiril.gate.intention import du_indices

    for n in range(0, 21):
        decided = list(range(5, 5 * n + 1, 5))
        for points in range(0, 17):
            got = compiled.du_indices(np.array(decided, np.int64), points).tolist()
            assert got == du_indices([0, *decided], points), (n, points)
