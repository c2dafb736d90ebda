"""Scenario name resolution and spec validation: errors name the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hiril.env.scenario import SCENARIO_DIR_ENV, ScenarioError, load_scenario, resolve_scenario, scenario_dir


@pytest.mark.parametrize("name", ["s0", "S0", "0", 0])
def test_names_resolve_to_bundled_spec(name):
    assert resolve_scenario(name) == scenario_dir() / "s0.json"


def test_bundled_specs_are_package_data_and_the_top_level_link_points_at_them(monkeypatch):
    import hiril

    monkeypatch.delenv(SCENARIO_DIR_ENV, raising=False)
    package_dir = Path(hiril.__file__).resolve().parent / "sumo_scenarios"
    assert scenario_dir() == package_dir  # found through the package: the same in a wheel (tests/deploy/test_wheel.py)
    top = Path(__file__).resolve().parents[2] / "sumo_scenarios"
    assert top.is_symlink() and top.resolve() == package_dir


def test_all_bundled_specs_load():
    names = [load_scenario(f"s{i}").name for i in range(6)]
    assert names == ["s0", "s1", "s2", "s3", "s4", "s5"]
    s0 = load_scenario("s0")
    assert len(s0.traffic) == 7 and {v.type for v in s0.traffic} == {"sedan"}
    assert all(v.speed == (3.0, 5.0) for v in s0.traffic)
    assert load_scenario("s1").traffic == () and load_scenario("s1").random_traffic is None


def test_the_held_out_roads_load_and_each_network_is_what_build_net_writes():
    """R1-R3 (issue 21): S0's traffic on other roads. The committed plain-XML source of every road is
    build_net's centre line (so `python -m hiril.env.build_net` reproduces the networks)."""
    import re

    from hiril.env.build_net import NET_DIR, ROADS, centre_line

    s0 = load_scenario("s0")
    for name, net in (("r1", "road_tight"), ("r2", "road_reverse"), ("r3", "road_bend")):
        spec = load_scenario(name)
        assert spec.network.name == f"{net}.net.xml" and spec.traffic == s0.traffic, name
    assert load_scenario("r3").goal_distance_m == 140.0
    for name, segments in ROADS.items():
        shape = re.search(r'shape="([^"]+)"', (NET_DIR / f"{name}.edg.xml").read_text()).group(1)
        assert shape == " ".join(f"{x:.3f},{y:.3f}" for x, y in centre_line(segments)), name
        assert (NET_DIR / f"{name}.net.xml").exists()


def test_env_var_overrides_scenario_dir(tmp_path, monkeypatch, base_spec):
    (tmp_path / "s0.json").write_text(json.dumps(base_spec(name="mine")))
    monkeypatch.setenv(SCENARIO_DIR_ENV, str(tmp_path))
    assert load_scenario("s0").name == "mine"


def test_user_spec_path_loads(write_spec, base_spec):
    path = write_spec(base_spec(name="user"))
    spec = load_scenario(str(path))
    assert spec.name == "user" and spec.path == path.resolve()


def test_missing_spec_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_scenario(tmp_path / "nope.json")
    with pytest.raises(FileNotFoundError, match="s0..s5"):
        load_scenario("s9")


def test_invalid_json_names_file(write_spec):
    path = write_spec("{not json")
    with pytest.raises(ScenarioError, match=str(path)):
        load_scenario(path)


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda s: s.pop("ego"), "ego"),
        (lambda s: s["ego"].pop("lane"), "ego.lane"),
        (lambda s: s.update(goal_distance_m="far"), "goal_distance_m"),
        (lambda s: s.update(traffic=[{"type": "tank", "lane": 0, "s": 5, "speed": 3}]), "traffic[0].type"),
        (lambda s: s.update(traffic=[{"type": "sedan", "lane": 0, "s": [9, 2], "speed": 3}]), "traffic[0].s"),
        (lambda s: s.update(network="missing.net.xml"), "network"),
        (lambda s: s.update(traffic=[{"type": {"sedan": 1, "tank": 1}, "lane": 0, "s": 5, "speed": 3}]),
         "traffic[0].type"),
        (lambda s: s.update(traffic=[{"type": {"sedan": 0}, "lane": 0, "s": 5, "speed": 3}]), "traffic[0].type.sedan"),
        (lambda s: s.update(traffic=[{"type": {}, "lane": 0, "s": 5, "speed": 3}]), "traffic[0].type"),
        (lambda s: s.update(random_traffic={"count": [3, 1], "types": {"sedan": 1}, "s": [0, 9],
                                            "lanes": [0], "speed": 3, "min_gap_m": 1}), "random_traffic.count"),
    ],
)
def test_malformed_spec_names_file_and_field(write_spec, base_spec, mutate, field):
    spec = base_spec()
    mutate(spec)
    path = write_spec(spec)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(path) in str(err.value) and f"'{field}'" in str(err.value)


def test_unknown_field_is_rejected(write_spec, base_spec):
    with pytest.raises(ScenarioError, match="unknown field"):
        load_scenario(write_spec(base_spec(trafic=[])))


def test_lane_beyond_road_fails_at_env_construction(write_spec, make_env, base_spec):
    path = write_spec(base_spec(traffic=[{"type": "sedan", "lane": 5, "s": 40.0, "speed": 3.0}]))
    with pytest.raises(ScenarioError, match=r"'traffic\[0\].lane' is lane 5"):
        make_env(str(path))


def test_unplaceable_random_traffic_names_field(write_spec, make_env, base_spec):
    rnd = {"count": [40, 40], "types": {"bus": 1.0}, "s": [0.0, 20.0], "lanes": [0], "speed": 3.0, "min_gap_m": 5.0}
    env = make_env(str(write_spec(base_spec(random_traffic=rnd))))
    with pytest.raises(ScenarioError, match="'random_traffic'"):
        env.reset(seed=0)


def test_a_type_mixture_that_could_overlap_fails_at_env_construction(write_spec, make_env, base_spec):
    """A bus (12 m) 7 m behind a sedan's centre overlaps it: named before any episode, not in the one that draws it."""
    traffic = [{"type": "sedan", "lane": 0, "s": 40.0, "speed": 3.0},
               {"type": {"sedan": 1, "bus": 1}, "lane": 0, "s": 33.0, "speed": 3.0}]
    with pytest.raises(ScenarioError, match=r"'traffic\[1\]' can overlap 'traffic\[0\]' in lane 0"):
        make_env(str(write_spec(base_spec(traffic=traffic))))
    traffic[1]["type"] = {"sedan": 1, "motorcycle": 1}  # 3.35 m of half-bodies within 7 m: fine
    make_env(str(write_spec(base_spec(traffic=traffic))))


def test_s0_types_keeps_s0s_positions_and_draws_every_type_per_episode():
    """s0_types (issue 21): each of S0's seven vehicles where S0 has it (the same seed places them
    alike), its vType drawn per episode from the mixture; S0 has no mixture and stays all sedans."""
    from collections import Counter

    from hiril.env.road import load_additional
    from hiril.env.traffic import sample_placements

    plain, mixed = load_scenario("s0"), load_scenario("s0_types")
    assert [(v.lane, v.s, v.speed) for v in plain.traffic] == [(v.lane, v.s, v.speed) for v in mixed.traffic]
    assert all(v.types and v.type_names == ("sedan", "truck", "bus", "motorcycle") for v in mixed.traffic)
    assert all(v.types == () and v.type_names == ("sedan",) for v in plain.traffic)
    vtypes = load_additional(plain.additional)[0]
    kinds, leader = Counter(), Counter()
    for seed in range(60):
        e0, p0 = sample_placements(plain, vtypes, 3, np.random.default_rng(seed))
        e1, p1 = sample_placements(mixed, vtypes, 3, np.random.default_rng(seed))
        assert [(p.lane, p.s) for p in p0] == [(p.lane, p.s) for p in p1]
        assert all(p.type == "sedan" for p in p0) and all(p.id.startswith(p.type) for p in p1)
        assert all(3.0 <= p.speed <= min(5.0, vtypes[p.type].max_speed) for p in p1)
        kinds.update(p.type for p in p1)
        leader[p1[0].type] += 1  # lane 1, 17 m ahead of the ego
    assert set(kinds) == {"sedan", "truck", "bus", "motorcycle"} and kinds["sedan"] > kinds["bus"]
    assert leader["truck"] + leader["bus"] >= 10  # a slow long vehicle ahead in ~40% of episodes


def test_s0_random_draws_s0s_density_at_random_positions():
    """s0_random (issue 21): seven vehicles of s0_types' mixture, placed anew each episode, never on the ego."""
    from hiril.env.road import load_additional
    from hiril.env.traffic import sample_placements

    spec = load_scenario("s0_random")
    assert spec.traffic == () and spec.random_traffic.count == (7, 7)
    assert dict(spec.random_traffic.types) == {t: w for t, w in load_scenario("s0_types").traffic[0].types}
    vtypes = load_additional(spec.additional)[0]
    layouts = set()
    for seed in range(10):
        ego, placed = sample_placements(spec, vtypes, 3, np.random.default_rng(seed))
        assert len(placed) == 7 and (ego.s, ego.lane) == (25.0, 1)
        for p in placed:
            if p.lane == ego.lane:
                assert abs(p.s - ego.s) >= 0.5 * (vtypes[p.type].length + vtypes["ego"].length) + 6.0
        layouts.add(tuple((p.lane, round(p.s, 1)) for p in placed))
    assert len(layouts) == 10


def test_a_bundled_spec_resolves_by_its_stem():
    assert resolve_scenario("s0_mixed") == scenario_dir() / "s0_mixed.json"
    with pytest.raises(FileNotFoundError, match="stem of a spec"):
        resolve_scenario("s0_nosuch")


@pytest.mark.parametrize("bad", [0.0, [0.0, 1.2], [1.2, 0.8], "fast", [1, 2, 3]])
def test_max_speed_factor_is_validated(write_spec, base_spec, bad):
    path = write_spec(base_spec(max_speed_factor=bad))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(path) in str(err.value) and "'max_speed_factor'" in str(err.value)


def test_max_speed_factor_changes_desired_speeds_not_placements():
    from hiril.env.road import load_additional
    from hiril.env.traffic import sample_placements

    plain, mixed = load_scenario("s0"), load_scenario("s0_mixed")
    assert mixed.max_speed_factor == (0.8, 1.2) and plain.max_speed_factor is None
    vtypes = load_additional(plain.additional)[0]
    for seed in range(20):
        e0, p0 = sample_placements(plain, vtypes, 3, np.random.default_rng(seed))
        e1, p1 = sample_placements(mixed, vtypes, 3, np.random.default_rng(seed))
        assert e0 == e1 and [(p.id, p.lane, p.s) for p in p0] == [(p.id, p.lane, p.s) for p in p1]
        assert all(p.max_speed is None for p in p0)
        assert all(4.8 <= p.max_speed <= 7.2 and p.speed <= p.max_speed for p in p1)
        assert all(q.speed == min(p.speed, q.max_speed) for p, q in zip(p0, p1))


def test_sumo_drives_each_vehicle_at_its_drawn_desired_speed(make_env):
    """In S0 no sedan exceeds the type's 6 m/s; with the factor, free drivers settle above and below."""
    finals = {}
    for name in ("s0", "s0_mixed"):
        env = make_env(name)
        env.reset(seed=3)
        for _ in range(60):  # 6 s: the free sedans reach their desired speeds (accel 1.5 m/s^2)
            _, _, terminated, truncated, _ = env.step(np.array([0.0, -1.0], dtype=np.float32))  # the ego stops
            assert not (terminated or truncated)
        finals[name] = [v.speed for v in env.scene().others]
        env.close()
    assert max(finals["s0"]) <= 6.0 + 1e-6
    assert max(finals["s0_mixed"]) > 6.1 and max(finals["s0_mixed"]) <= 7.2 + 1e-6
