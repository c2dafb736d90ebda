"""Cross-observation evaluation (hiril.env.obs_adapt): a policy trained on S0-S5's kinematic layout
("paper", 66) driven on a city scenario ("city-v1", 94) and back, on real libsumo envs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("libsumo")

from hiril.env import DriveEnv  # noqa: E402
from hiril.env.city import CITY_OBS_SIZE  # noqa: E402
from hiril.env.obs_adapt import PAPER_SIZE, ObservationAdapter, obs_version_of, to_city, to_paper  # noqa: E402


def test_scenarios_name_their_observation_version() -> None:
    assert obs_version_of("0") == "paper" and obs_version_of("s3") == "paper"
    assert obs_version_of("c3") == "city-v1" and obs_version_of("c1") == "city-v1"


def test_a_paper_observation_reads_as_an_open_road_city_one_step_by_step() -> None:
    raw, wrapped = DriveEnv("0"), ObservationAdapter(DriveEnv("0"), "city-v1")
    try:
        assert wrapped.observation_space.shape == (CITY_OBS_SIZE,)
        o_raw, _ = raw.reset(seed=3)
        o, _ = wrapped.reset(seed=3)
        lane_end = []
        for _ in range(30):
            assert o.shape == (CITY_OBS_SIZE,) and o.dtype == np.float32
            np.testing.assert_array_equal(o[:PAPER_SIZE], o_raw)  # the same env, the same seed: the prefix
            assert not o[PAPER_SIZE:PAPER_SIZE + 18].any()  # no crossing / oncoming vehicles on S0
            city = o[84:94]
            assert city[0] == 0 and city[1] == pytest.approx(1.5) and not city[2:5].any()  # no signal
            assert city[5] == pytest.approx(1.5) and city[6] == 0 and city[8] == 1 and city[9] == 0
            base = wrapped.unwrapped
            assert city[7] == pytest.approx(min(base.road.length - base._s, 150.0) / 100.0, abs=1e-6)
            lane_end.append(float(city[7]))
            a = np.array([0.5, 0.0], np.float32)
            o_raw, *_ = raw.step(a)
            o, _, term, trunc, _ = wrapped.step(a)
            if term or trunc:
                break
        assert lane_end[-1] <= lane_end[0]  # the road's end comes nearer as the ego drives (or stays past 150 m)
    finally:
        raw.close()
        wrapped.close()


def test_a_city_observation_reads_as_its_first_66_entries() -> None:
    raw, wrapped = DriveEnv("c3"), ObservationAdapter(DriveEnv("c3"), "paper")
    try:
        assert wrapped.observation_space.shape == (PAPER_SIZE,)
        o_raw, _ = raw.reset(seed=5)
        o, _ = wrapped.reset(seed=5)
        np.testing.assert_array_equal(o, o_raw[:PAPER_SIZE])
        for _ in range(10):
            o_raw, *_ = raw.step(np.zeros(2, np.float32))
            o, *_ = wrapped.step(np.zeros(2, np.float32))
        np.testing.assert_array_equal(o, o_raw[:PAPER_SIZE])
    finally:
        raw.close()
        wrapped.close()


def test_wrong_sizes_and_bev_are_refused_with_what_to_do() -> None:
    with pytest.raises(ValueError, match="94 entries"):
        to_paper(np.zeros(66, np.float32))
    with pytest.raises(ValueError, match="obs_slots='nearest'"):
        to_city(np.zeros(48, np.float32), 100.0)
    env = DriveEnv("0", obs="bev")
    try:
        with pytest.raises(ValueError, match="only the kinematic observation"):
            ObservationAdapter(env, "city-v1")
    finally:
        env.close()


def _run(path: Path, scenario: str, obs_dim: int) -> Path:
    """A run directory trained (as it were) on ``scenario``: an untrained HiRIL agent as last.pt."""
    from hiril.agents import make_agent

    (path / "checkpoints").mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"algo": "hiril", "scenario": scenario, "obs": "kinematic",
                                                  "obs_gaps": True, "obs_slots": "lanes"}))
    torch.save({"agent": make_agent("hiril", (obs_dim,), 2).state_dict(), "episode": 0},
               path / "checkpoints" / "last.pt")
    return path


@pytest.mark.parametrize(("trained", "dim", "tested", "reads"), [
    ("0", PAPER_SIZE, "c3", "city-v1->paper"),  # today's S0 policy zero-shot on a city scenario
    ("c3", CITY_OBS_SIZE, "0", "paper->city-v1"),  # a city policy on the paper's road
])
def test_evaluate_drives_a_policy_on_the_other_layout_and_says_so(tmp_path: Path, trained: str, dim: int,
                                                                  tested: str, reads: str) -> None:
    from hiril.train.evaluate import EvalConfig, evaluate, format_table

    run = _run(tmp_path / "run", trained, dim)
    out = evaluate(EvalConfig(run=run, scenarios=f"{trained},{tested}", episodes=1, progress=False))
    assert out["adapted"] == {tested: reads}  # the training scenario itself is read as it is
    assert out["scenarios"][tested]["episodes"] == 1 and out["scenarios"][trained]["episodes"] == 1
    assert reads in format_table(out)
    city = "c3"  # the city scenario counts the red lights the ego ran, the road has none to count
    assert 0.0 <= out["scenarios"][city]["red_light_episode_rate"] <= 1.0
    assert "red_light_episode_rate" not in out["scenarios"]["0"]
    assert all(0.0 <= r["timeout_rate"] <= 1.0 for r in out["scenarios"].values())
