"""bench/env.py runs end to end on a tiny budget (real libsumo, a real sumo child for traci) and ends
with one JSON line: every variant stepped, and a default kinematic step is split into SumoSim's
floor and the env's Python, part by part."""

from __future__ import annotations

from bench_cli import run_bench


def test_env_bench_splits_a_step_into_the_sumo_floor_and_python_parts() -> None:
    last = run_bench("env.py", "--steps", "200", "--repeats", "1", timeout=240)
    for key in ("raw_steps_per_s", "raw_ego_moveto_steps_per_s", "kinematic_steps_per_s", "bev_steps_per_s",
                "kinematic_moveto_steps_per_s", "kinematic_traci_steps_per_s", "default_kinematic_steps_per_s"):
        assert last[key] > 0, key
    assert last["default_placement"] == "moveTo"  # S0 is one edge: the fast placement is the default
    # the split adds up: a step is the floor plus the Python measured in the loop (each rounded to 0.1 us)
    assert abs(last["step_us"] - last["sumo_floor_us"] - last["python_in_loop_us"]) <= 0.15
    assert abs(last["step_us"] - 1e6 / last["default_kinematic_steps_per_s"]) <= 0.1
    parts = last["python_parts_us"]
    for key in ("command_and_bicycle", "projection", "read_traffic", "collision_test", "observation",
                "reward_and_info"):
        assert parts[key] > 0, key
    assert parts["vehicles_in_context"] >= 1  # the state the parts were timed on has traffic to observe
    named = sum(v for k, v in parts.items() if k not in ("vehicles_in_context", "observation_in_loop"))
    assert abs(last["python_parts_sum_us"] - named) <= 0.1
    assert abs(last["python_budget_for_10k_us"] - (100.0 - last["sumo_floor_us"])) <= 0.11
