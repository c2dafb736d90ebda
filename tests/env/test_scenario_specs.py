"""Scenario name resolution and spec validation: errors name the file and the field."""

from __future__ import annotations

import json

import pytest

from hiril.env.scenario import SCENARIO_DIR_ENV, ScenarioError, load_scenario, resolve_scenario, scenario_dir


@pytest.mark.parametrize("name", ["s0", "S0", "0", 0])
def test_names_resolve_to_bundled_spec(name):
    assert resolve_scenario(name) == scenario_dir() / "s0.json"


def test_all_bundled_specs_load():
    names = [load_scenario(f"s{i}").name for i in range(6)]
    assert names == ["s0", "s1", "s2", "s3", "s4", "s5"]
    s0 = load_scenario("s0")
    assert len(s0.traffic) == 7 and {v.type for v in s0.traffic} == {"sedan"}
    assert all(v.speed == (3.0, 5.0) for v in s0.traffic)
    assert load_scenario("s1").traffic == () and load_scenario("s1").random_traffic is None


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
