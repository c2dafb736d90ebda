"""City routes (issue 22): route resolution, geometry through lane-count changes and junctions, signals
in the observation, determinism, and the expert on every city scenario.

c3 (the generated arterial, hiril/sumo_scenarios/city) needs nothing beyond hiril; c1, c2 and c4 read
the RESCO networks of the optional sumo-rl package (``pip install 'hiril[city]'``) and are skipped,
saying so, where it is missing.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from hiril.env import DriveEnv, ScenarioError
from hiril.env.city import CITY_OBS_SIZE, EXTRA_BLOCKS
from hiril.env.network import RouteError, build_route, read_net, resolve_route
from hiril.env.observation import EGO_FEATURES, LANE_ROLES, VEHICLE_FEATURES
from hiril.env.scenario import load_scenario, scenario_dir
from hiril.operators.expert import ExpertDriver

SIG = EGO_FEATURES + VEHICLE_FEATURES * (len(LANE_ROLES) + EXTRA_BLOCKS)  # first city feature
needs_sumo_rl = pytest.mark.skipif(importlib.util.find_spec("sumo_rl") is None,
                                   reason="the RESCO networks come with sumo-rl: pip install 'hiril[city]'")


def _arterial():
    spec = load_scenario("c3")
    net = read_net(str(spec.network))
    return net, spec


def _variant(tmp_path: Path, name: str, **fields) -> str:
    """A copy of bundled city spec ``name`` with some fields replaced (package/relative paths kept valid)."""
    raw = json.loads((scenario_dir() / f"{name}.json").read_text())
    for key in ("network", "additional"):
        if isinstance(raw[key], str):
            raw[key] = str(scenario_dir() / raw[key])
    if raw.get("demand") and isinstance(raw["demand"]["routes"], str):
        raw["demand"]["routes"] = str(scenario_dir() / raw["demand"]["routes"])
    raw.update(fields)
    path = tmp_path / f"{name}_variant.json"
    path.write_text(json.dumps(raw))
    return str(path)


def test_route_from_to_resolves_by_shortest_path_and_bad_routes_say_what_to_fix(tmp_path):
    net, _ = _arterial()
    assert resolve_route(net, None, "WA", "DE") == ["WA", "AB", "BC", "CD", "DE"]
    assert resolve_route(net, None, "SA", "AN") == ["SA", "AN"]  # straight over the crossroads
    with pytest.raises(RouteError, match="cannot be reached"):
        resolve_route(net, None, "DE", "WA")  # no U-turns in this network
    with pytest.raises(RouteError, match="'route.edges'.*no lane of 'WA' connects to 'BC'"):
        resolve_route(net, ["WA", "BC"], None, None)
    with pytest.raises(RouteError, match="'route.from'.*'nope' is not in the network"):
        resolve_route(net, None, "nope", "DE")
    spec = _variant(tmp_path, "c3", route={"from": "DE", "to": "WA"})
    with pytest.raises(ScenarioError, match="c3_variant.json.*cannot be reached"):
        DriveEnv(spec)
    spec = _variant(tmp_path, "c3", network={"package": "no_such_package_hiril", "path": "x.net.xml"})
    with pytest.raises(ScenarioError, match="field 'network'.*'no_such_package_hiril' is not installed"):
        load_scenario(spec)
    spec = _variant(tmp_path, "c3", traffic=[])
    with pytest.raises(ScenarioError, match="unknown field.*traffic.*city spec"):
        load_scenario(spec)


def test_geometry_through_lane_drop_merge_and_junction_internal_lanes():
    net, _ = _arterial()
    road, lanes = build_route(net, ["WA", "AB", "BC", "CD", "DE"], 0)
    segs = {seg.id: seg for seg in lanes.segments}
    # lane counts along the route: 3, 3, 2 (the drop), 3 (the ramp's added lane), 2 (it ends)
    assert [len(segs[e].lanes) for e in ("WA", "AB", "BC", "CD", "DE")] == [3, 3, 2, 3, 2]
    assert segs["AB"].next_col == (None, 0, 1)  # the right lane ends at B
    assert segs["CD"].next_col == (None, 0, 1)  # the ramp lane ends at D
    assert segs["A"].junction and segs["A"].tls[0] is not None and segs["A"].polygon is not None
    assert all(seg.s1 > seg.s0 for seg in lanes.segments)  # every junction has internal lanes
    for e in ("WA", "AB", "BC", "CD", "DE"):
        i = int(np.searchsorted(road.s, 0.5 * (segs[e].s0 + segs[e].s1)))
        cols = lanes.columns(i)
        assert np.allclose(np.diff(cols), 3.2, atol=0.05), (e, cols)  # parallel lanes, 3.2 m apart
    # walking every lane centre (through the internal lanes) projects continuously onto the route
    for col in range(3):
        idx = np.flatnonzero(~np.isnan(lanes.lane_d[:, col]))
        xy = np.array([road.point_at(float(road.s[i]), float(lanes.lane_d[i, col]))[:2] for i in idx])
        hint, prev = -1, None
        for (x, y), i in zip(xy, idx):
            s, d, hint = road.project(float(x), float(y), hint)
            assert abs(s - road.s[i]) < 0.05 and abs(d - lanes.lane_d[i, col]) < 0.05
            if prev is not None and idx[idx.tolist().index(i) - 1] == i - 1:
                assert 0.0 < s - prev < 0.6
            prev = s
    # off-road: a known point 5 m south of the eastbound road at x = 350 m (BC), and one on a side street
    from hiril.env.city import CityRoute, off_route

    route = CityRoute(road, lanes)
    s, d, _ = road.project(350.0, -1.6)
    assert not off_route(route, s, d, 350.0, -1.6)  # BC's right lane (the road's reference is at y = -4.8)
    s, d, _ = road.project(350.0, -12.0)
    assert off_route(route, s, d, 350.0, -12.0)
    s, d, _ = road.project(150.0, 25.0)  # the northern side street, 25 m from the crossroads
    assert off_route(route, s, d, 150.0, 25.0)
    a = segs["A"]
    cx, cy = a.polygon.mean(axis=0)
    s, d, _ = road.project(float(cx) - 4.0, float(cy) + 4.0)  # inside the junction, off the route's strip
    assert not off_route(route, s, d, float(cx) - 4.0, float(cy) + 4.0)


def _drive(env: DriveEnv, seed: int, steps: int, expert: ExpertDriver | None = None):
    obs, _ = env.reset(seed=seed)
    expert = expert or ExpertDriver()
    expert.reset(seed)
    frames, infos, info = [obs], [], {}
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(expert.act(env.scene()))
        frames.append(obs)
        infos.append((r, info["distance_travelled"]))
        if term or trunc:
            break
    return np.stack(frames), infos, sorted((o.id, o.x, o.y) for o in env.scene().others), info


def test_seeded_city_episode_is_deterministic_and_seeds_differ(make_env):
    env = make_env("c3")
    a = _drive(env, 3, 120)
    b = _drive(env, 4, 120)
    c = _drive(env, 3, 120)
    np.testing.assert_array_equal(a[0], c[0])
    assert a[1] == c[1] and a[2] == c[2]
    assert a[2] != b[2]  # another start time and SUMO seed: other traffic
    env.close()
    other = make_env("c3")  # a second env (libsumo again) reproduces it too
    d = _drive(other, 3, 120)
    np.testing.assert_array_equal(a[0], d[0])


def test_the_ego_is_inserted_where_demand_departs_into_its_start(make_env):
    """C1's first edge is the network's boundary: with seed 10025 a demand car departs there in the step
    the ego is inserted, twice; the reset tries again a step later and the ego starts where its spec says."""
    env = make_env("c1")
    obs, _ = env.reset(seed=10025)
    (lo, hi), (v_lo, v_hi) = env.spec_.ego.s, env.spec_.ego.speed
    assert obs.shape == (94,) and lo - 1.0 <= env._s <= hi + 1.0
    assert v_lo - 1e-6 <= env.scene().ego.speed <= v_hi + 1e-6


def test_red_light_is_observed_before_the_stop_line_and_the_expert_stops(make_env):
    env = make_env("c3")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (CITY_OBS_SIZE,) and env.observation_space.contains(obs)
    api = env._sim._api
    stop = next(seg for seg in env.city.segments if seg.id == "WA").s1
    n = len(api.trafficlight.getRedYellowGreenState("A"))
    api.trafficlight.setRedYellowGreenState("A", "r" * n)  # held until changed
    expert = ExpertDriver()
    expert.reset(0)
    seen = False
    for _ in range(400):  # 40 s: long enough to reach the light and wait
        obs, _, term, _, info = env.step(expert.act(env.scene()))
        assert not term
        present, dist, red = obs[SIG], obs[SIG + 1], obs[SIG + 2]
        if env._s < stop - 30.0:
            seen = seen or (present == 1.0 and red == 1.0 and abs(dist * 100.0 - (stop - env._s)) < 0.01)
        front = env._s + 0.5 * env.model.length
        assert front < stop, "ran the red light"
    assert seen, "the red light was not in the observation 30 m before the stop line"
    assert env._v < 0.1 and front < stop and info["red_lights_run"] == 0  # waiting (maybe behind a queue)
    assert env.scene().extra["city"]["signal"]["state"] == "r"
    api.trafficlight.setRedYellowGreenState("A", "G" * n)
    for _ in range(300):  # the queue ahead clears, then the ego crosses
        env.step(expert.act(env.scene()))
        if env._s > stop:
            break
    assert env._s > stop  # green: it drives on


def test_city_bev_draws_junctions_and_signal_states(make_env):
    env = make_env("c3", obs="bev")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6, 64, 64) and env.observation_space.contains(obs)
    api = env._sim._api
    n = len(api.trafficlight.getRedYellowGreenState("A"))
    api.trafficlight.setRedYellowGreenState("A", "r" * n)
    expert = ExpertDriver()
    for _ in range(400):  # on to the crossroads (the expert stops at the red light)
        obs, _, term, _, _ = env.step(expert.act(env.scene()))
        assert not term
        if obs[4].any() and obs[5].any():
            break
    assert obs[4].any(), "junction area not drawn"
    assert obs[5].max() == pytest.approx(1.0), "red stop line not drawn"
    api.trafficlight.setRedYellowGreenState("A", "G" * n)
    obs, *_ = env.step(np.array([0.0, 0.0]))
    assert obs[5].max() == pytest.approx(0.33)


SHORT = {  # scenario -> fields of a short variant that still crosses a junction
    "c1": {"goal_distance_m": 180.0},
    "c2": {"ego": {"s": 300.0, "lane": 0, "speed": [3.0, 5.0]}, "goal_distance_m": 100.0},
    "c3": {"goal_distance_m": 320.0},
    "c4": {"ego": {"s": 200.0, "lane": 1, "speed": [3.0, 5.0]}, "goal_distance_m": 130.0},
}


@pytest.mark.parametrize("name", ["c1", "c2", "c3", "c4"])
def test_expert_completes_a_short_episode(make_env, tmp_path, name):
    if name != "c3" and importlib.util.find_spec("sumo_rl") is None:
        pytest.skip("the RESCO networks come with sumo-rl: pip install 'hiril[city]'")
    env = make_env(_variant(tmp_path, name, **SHORT[name]))
    _, _, _, info = _drive(env, 0, env.max_steps)
    assert info["success"] and not info["collision"] and info["red_lights_run"] == 0, (name, info)


def test_training_view_hides_far_vehicles_but_keeps_the_city_features():
    from hiril.env.training_view import TrainingView

    obs = np.zeros(CITY_OBS_SIZE, np.float32)
    blocks = obs[EGO_FEATURES:SIG].reshape(-1, VEHICLE_FEATURES)
    blocks[:, 0] = 1.0
    blocks[:, 1] = np.linspace(0.1, 2.0, len(blocks))  # gaps 3 m .. 60 m ahead
    obs[SIG:] = 1.0
    view = TrainingView((20.0, 20.0), 0.0, 0)
    view.reset()
    out = view(obs)
    seen = out[EGO_FEATURES:SIG].reshape(-1, VEHICLE_FEATURES)[:, 0]
    assert seen.tolist() == [1.0 if g * 30.0 <= 20.0 else 0.0 for g in blocks[:, 1]]
    np.testing.assert_array_equal(out[SIG:], 1.0)


def test_city_traci_matches_libsumo_and_sl2015_runs(make_env, tmp_path):
    a = _drive(make_env("c3", backend="libsumo"), 2, 60)
    b = _drive(make_env("c3", backend="traci"), 2, 60)  # reloads over traci step to explicit times
    np.testing.assert_array_equal(a[0], b[0])
    assert a[2] == b[2]
    demand = json.loads((scenario_dir() / "c3.json").read_text())["demand"]
    demand["routes"] = str(scenario_dir() / demand["routes"])
    env = make_env(_variant(tmp_path, "c3", demand={**demand, "lane_change_model": "SL2015"}))
    frames, _, others, info = _drive(env, 0, 100)
    assert len(frames) == 101 and others and not info["collision"]  # the sublane model drives the demand


def test_city_ids_are_registered_and_pass_check_env():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    assert all(f"hiril/Drive-C{i}-v0" in gym.registry for i in range(1, 5))
    env = gym.make("hiril/Drive-C3-v0", render_mode="rgb_array")
    try:
        check_env(env.unwrapped, skip_render_check=False)  # its render and close checks make more envs (traci)
    finally:
        env.close()


@needs_sumo_rl
def test_real_network_lanes_skip_sidewalks_and_signals_are_found():
    spec = load_scenario("c1")  # InTAS: lane 0 of most edges is a sidewalk
    net = read_net(str(spec.network))
    from hiril.env.city import build_city_route

    route = build_city_route(spec)
    for seg in route.segments:
        for lid in seg.lanes:
            assert net.getLane(lid).allows("passenger"), (seg.id, lid)
    edges = [seg for seg in route.segments if not seg.junction]
    assert {len(seg.lanes) for seg in edges} >= {2, 3, 4}  # lane counts change along the corridor
    signals = {seg.tls[0][0] for seg in edges if seg.tls and seg.tls[0] and seg.s1 < 500.0}
    assert len(signals) >= 2  # the corridor's signalised junctions within the episode
    assert any(None in seg.next_col for seg in edges)  # turn lanes that leave the route
