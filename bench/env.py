"""Env speed: raw libsumo stepping of the same traffic vs DriveEnv.step (kinematic, bev), and reset,
on both SUMO backends (EnvConfig.backend: libsumo in-process, traci over a loopback socket).

    python bench/env.py [--steps 3000] [--scenario s0] [--city c1] [--city-only]

All in one process, one after the other, so each variant has the machine alone:

1. raw libsumo: the scenario's seed-0 vehicles, simulationStep only (SUMO drives the ego);
2. raw libsumo + ego: the env's own SUMO layer (SumoSim) on the same placements: ego
   placement (moveTo, and moveToXY(keepRoute=2)) + setSpeed, simulationStep, one context
   read per step, the ego replaying the expert's seed-0 poses (the SUMO floor under DriveEnv.step);
3. reset options on that simulation: simulation.load, loadState, remove + re-add;
4. DriveEnv.step with obs="kinematic" and obs="bev" (ego_placement "moveToXY", then "moveTo";
   the default "auto" is moveTo on S0-S5: ``default_*`` in the JSON), replaying the expert's seed-0
   actions open loop (recorded untimed first; replay is deterministic, so the traffic is
   the same), resets excluded; DriveEnv.reset timed separately;
5. the same on backend="traci" (a sumo child process per env, one socket round trip per
   SUMO call): SumoSim's floor, DriveEnv.step kinematic and bev (moveToXY), DriveEnv.reset.

With ``--city NAME`` (a city scenario, hiril.env.city; ``--city-only`` skips 1-5) the same run adds,
interleaved over the rounds, on that network with its demand (the seed-0 episode's start time,
SUMO seed and warm-up, reset excluded):

6. raw libsumo: simulationStep only (SUMO drives the ego, along its route);
7. SumoSim: the ego replaying the expert's seed-0 poses with moveToXY(keepRoute=1) + setSpeed,
   simulationStep, one context read (the floor under a city DriveEnv.step);
8. DriveEnv.step kinematic ("city-v1") and bev, the expert's seed-0 actions open loop; DriveEnv.reset
   (a simulation.load plus the warm-up).

Prints a side-by-side table, then ONE final JSON line with raw_steps_per_s,
kinematic_steps_per_s, bev_steps_per_s, reset_ms, the traci figures
(kinematic_traci_steps_per_s, ..., and the ratios traci_over_libsumo_kinematic / _bev)
and the rest; step_us, sumo_floor_us and python_in_loop_us split a default kinematic step into
SumoSim's floor and the env's Python, and python_parts_us times each Python part alone.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

from hiril.env import DriveEnv, EnvConfig
from hiril.env.road import load_additional, load_road
from hiril.env.scenario import load_scenario
from hiril.env.sumo_sim import SumoSim, sumo_command
from hiril.env.traffic import sample_placements
from hiril.operators.expert import ExpertDriver


def _add_all(ls, spec, ego, others, vtypes) -> None:
    for p in [ego, *others]:
        ls.vehicle.add(p.id, spec.route, p.type, depart="now", departLane=str(p.lane),
                       departPos=f"{p.s + 0.5 * vtypes[p.type].length:.3f}", departSpeed="0")
    ls.simulationStep()
    for p in [ego, *others]:
        ls.vehicle.setPreviousSpeed(p.id, p.speed)


def _remove_all(ls) -> None:
    for vid in ls.vehicle.getIDList():
        ls.vehicle.remove(vid)


def bench_raw(spec, steps: int, poses: list[tuple]) -> dict[str, float]:
    episode = len(poses)
    import libsumo as ls

    vtypes, routes = load_additional(spec.additional)
    road = load_road(spec.network, routes[spec.route])
    ego, others = sample_placements(spec, vtypes, road.num_lanes, np.random.default_rng(0))
    ls.start(sumo_command(spec, 0.1))
    try:
        _add_all(ls, spec, ego, others, vtypes)
        t0 = time.perf_counter()
        for k in range(steps):
            if k and k % episode == 0:
                _remove_all(ls)
                _add_all(ls, spec, ego, others, vtypes)
            ls.simulationStep()
        raw = steps / (time.perf_counter() - t0)

        raw_ego = 0.0  # measured below through SumoSim, with exactly the env's SUMO calls
        n = 50
        t0 = time.perf_counter()
        for _ in range(n):
            _remove_all(ls)
            _add_all(ls, spec, ego, others, vtypes)
        readd_ms = (time.perf_counter() - t0) / n * 1e3
        with tempfile.TemporaryDirectory() as tmp:
            state = os.path.join(tmp, "state.xml")
            ls.simulation.saveState(state)
            t0 = time.perf_counter()
            for _ in range(n):
                ls.simulation.loadState(state)
            load_state_ms = (time.perf_counter() - t0) / n * 1e3
        t0 = time.perf_counter()
        for _ in range(10):
            ls.simulation.load(sumo_command(spec, 0.1)[1:])
            _add_all(ls, spec, ego, others, vtypes)
        load_ms = (time.perf_counter() - t0) / 10 * 1e3
    finally:
        ls.close()
    raw_ego = bench_sim_floor(spec, road, ego, others, vtypes, steps, poses, "moveToXY")
    raw_moveto = bench_sim_floor(spec, road, ego, others, vtypes, steps, poses, "moveTo")
    raw_traci = bench_sim_floor(spec, road, ego, others, vtypes, steps, poses, "moveToXY", "traci")
    return {"raw_steps_per_s": raw, "raw_ego_steps_per_s": raw_ego, "raw_ego_moveto_steps_per_s": raw_moveto,
            "raw_ego_traci_steps_per_s": raw_traci,
            "reset_readd_ms": readd_ms, "reset_loadstate_ms": load_state_ms, "reset_load_ms": load_ms}


def spec_edge(spec) -> str:
    return load_additional(spec.additional)[1][spec.route][0]


def bench_sim_floor(spec, road, ego, others, vtypes, steps: int, poses: list[tuple], placement: str,
                    backend: str = "libsumo") -> float:
    """SumoSim (the env's SUMO layer: ego placement + setSpeed + step + context read), the ego
    replaying the expert's collision-free poses."""
    episode = len(poses)
    sim = SumoSim(spec, 0.1, EnvConfig().context_range_m, backend)
    lengths = {k: v.length for k, v in vtypes.items()}
    try:
        sim.reset(ego, vtypes["ego"].length, others, lengths)
        edge = spec_edge(spec)
        t0 = time.perf_counter()
        for k in range(steps):
            if k and k % episode == 0:
                sim.reset(ego, vtypes["ego"].length, others, lengths)
            x, y, h, v, s, lane = poses[k % episode]
            if placement == "moveTo":
                sim.move_ego_on_lane(edge, lane, s, v, vtypes["ego"].length, road.length, 0.1)
            else:
                sim.move_ego(x, y, h, v, vtypes["ego"].length, lane)
            sim.step()
            sim.context()
        return steps / (time.perf_counter() - t0)
    finally:
        sim.close()


def expert_actions(scenario: str) -> tuple[list[np.ndarray], list[tuple]]:
    """The expert's seed-0 actions and the ego poses (x, y, heading, speed, s, lane) they produce."""
    env = DriveEnv(scenario, backend="libsumo")
    try:
        env.reset(seed=0)
        expert, actions, poses = ExpertDriver(), [], []
        while True:
            a = expert.act(env.scene())
            actions.append(a)
            _, _, term, trunc, _ = env.step(a)
            e = env.scene().ego
            lane = e.lane_index if env.city is None else env.city.segments[e_seg(env)].sumo_index[e.lane_index]
            poses.append((e.x, e.y, e.heading, e.speed, e.distance_along_route, lane))
            if term or trunc:
                return actions, poses
    finally:
        env.close()


def e_seg(env: DriveEnv) -> int:
    """The ego's route segment (city scenarios)."""
    return env.scene().extra["city"]["segment"]


def bench_env(scenario: str, obs: str, actions: list[np.ndarray], steps: int,
              placement: str = "moveToXY", backend: str = "libsumo", resets: int = 200) -> tuple[float, float]:
    env = DriveEnv(scenario, obs=obs, config=EnvConfig(ego_placement=placement, backend=backend))
    try:
        done, elapsed = 0, 0.0
        while done < steps:
            env.reset(seed=0)
            t0 = time.perf_counter()
            for a in actions[: steps - done]:
                env.step(a)
            elapsed += time.perf_counter() - t0
            done += min(len(actions), steps - done)
        t0 = time.perf_counter()
        for k in range(resets):
            env.reset(seed=k)
        reset_ms = (time.perf_counter() - t0) / max(resets, 1) * 1e3
    finally:
        env.close()
    return steps / elapsed, reset_ms


def city_raw(scenario: str, steps: int, poses: list[tuple] | None) -> float:
    """SumoSim on a city scenario's seed-0 episode: simulationStep alone (poses None: SUMO drives the ego) or
    with the ego replaying ``poses`` (moveToXY keepRoute=1 + setSpeed + step + context)."""
    env = DriveEnv(scenario, backend="libsumo")  # the seed-0 episode's start time and SUMO seed
    env.reset(seed=0)
    begin, seed = env._episode_begin, env._sumo_seed
    first = env.city.segments[0]
    lane_id, edges = first.lanes[first.sumo_index.index(env.spec_.ego.lane)], list(env.city.lanes.edges)
    ego_p = sample_placements(env.spec_, env.vtypes, 1 + env.spec_.ego.lane, np.random.default_rng(0))[0]
    length = env.model.length
    env.close()
    sim = SumoSim(env.spec_, 0.1, EnvConfig().context_range_m, "libsumo")
    try:
        done, elapsed = 0, 0.0
        while done < steps:
            sim.reset_city(ego_p, length, edges, lane_id, begin, seed)
            n = min(steps - done, len(poses) if poses else steps)
            t0 = time.perf_counter()
            if poses is None:
                sim._api.vehicle.setSpeedMode("ego", 31)  # SUMO drives it: safe speeds, signals obeyed
                for _ in range(n):
                    sim.step()
            else:
                for x, y, h, v, _, lane in poses[:n]:
                    sim.move_ego(x, y, h, v, length, lane, keep_route=1)
                    sim.step()
                    sim.context()
            elapsed += time.perf_counter() - t0
            done += n
        return steps / elapsed
    finally:
        sim.close()


def city_rounds(scenario: str, steps: int, actions: list[np.ndarray], poses: list[tuple]) -> dict[str, float]:
    kin, reset_ms = bench_env(scenario, "kinematic", actions, steps, resets=10)
    bev, _ = bench_env(scenario, "bev", actions, steps, resets=0)
    return {"city_raw_steps_per_s": city_raw(scenario, steps, None),
            "city_sim_floor_steps_per_s": city_raw(scenario, steps, poses),
            "city_kinematic_steps_per_s": kin, "city_bev_steps_per_s": bev, "city_reset_ms": reset_ms}


def step_parts(scenario: str, actions: list[np.ndarray], calls: int = 2000) -> dict[str, float]:
    """Microseconds per call of each Python part of DriveEnv.step (default placement, kinematic),
    each timed alone (best of 5 x ``calls``) on the state halfway through the expert's seed-0
    episode: what the env adds on top of SumoSim's floor, part by part. Parts run alone hit warm
    caches, so their sum is below what the same code costs between two SUMO steps; hence also
    ``observation_in_loop``: whole episodes with the observation replaced by a constant, the
    difference per step."""
    import timeit

    from hiril.env import drive_env as de

    env = DriveEnv(scenario)
    try:
        env.reset(seed=0)
        for a in actions[: len(actions) // 2]:
            env.step(a)
        sim, m, rc = env._require_sim(), env.model, env.cfg.reward
        a = actions[len(actions) // 2]
        parts = {
            "command_and_bicycle": lambda: de.bicycle_step(env._x, env._y, env._psi, env._v,
                                                           m.steer_angle(env._command(a)[0]), m.acceleration(0.1),
                                                           0.1, m),
            "projection": lambda: env.road.project(env._x, env._y, env._idx),
            "read_traffic": env._read_traffic,
            "collision_test": lambda: env._collision_partner(sim),
            "observation": env._observe,
            "reward_and_info": lambda: env._info(de.reward_terms(
                rc, 0.5, env._lane_offset(), env._lane_width(), env._heading_error(), 0.0, 0.1, False, False,
                False), False, None, False, False, False),
        }
        out = {k: min(timeit.repeat(f, number=calls, repeat=5)) / calls * 1e6 for k, f in parts.items()}
        out["vehicles_in_context"] = len(env._traffic)

        def episode_us() -> float:  # best of 15 whole expert episodes, us per step
            best = float("inf")
            for _ in range(15):
                env.reset(seed=0)
                t0 = time.perf_counter()
                for a in actions:
                    env.step(a)
                best = min(best, (time.perf_counter() - t0) / len(actions) * 1e6)
            return best

        # The observation's cost between two SUMO steps: the same episodes with it replaced by a constant.
        full = episode_us()
        const = env._observe()
        env._observe = lambda: const
        out["observation_in_loop"] = full - episode_us()
        return out
    finally:
        env.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--scenario", default="s0")
    ap.add_argument("--repeats", type=int, default=5,
                    help="interleaved rounds of every variant; medians are reported (the machine is shared)")
    ap.add_argument("--city", default=None, help="also time this city scenario (c1..c4) against raw SUMO on it")
    ap.add_argument("--city-only", action="store_true", help="with --city: only the city rows")
    args = ap.parse_args()
    if args.city_only:
        if not args.city:
            ap.error("--city-only needs --city NAME")
        return city_main(args)
    spec = load_scenario(args.scenario)
    actions, poses = expert_actions(args.scenario)
    rounds: dict[str, list] = {}
    for _ in range(args.repeats):  # interleaved, so a noisy moment hits every variant alike
        for name, obs, placement, backend in (
                ("kin", "kinematic", "moveToXY", "libsumo"), ("bev", "bev", "moveToXY", "libsumo"),
                ("kin_mt", "kinematic", "moveTo", "libsumo"), ("bev_mt", "bev", "moveTo", "libsumo"),
                ("kin_traci", "kinematic", "moveToXY", "traci"), ("bev_traci", "bev", "moveToXY", "traci")):
            rounds.setdefault(name, []).append(bench_env(args.scenario, obs, actions, args.steps, placement, backend))
        rounds.setdefault("raw", []).append(bench_raw(spec, args.steps, poses))
    med = lambda xs: float(np.median(xs))  # noqa: E731
    raw = {k: med([r[k] for r in rounds["raw"]]) for k in rounds["raw"][0]}
    kin, reset_kin = med([r[0] for r in rounds["kin"]]), med([r[1] for r in rounds["kin"]])
    bev, reset_bev = med([r[0] for r in rounds["bev"]]), med([r[1] for r in rounds["bev"]])
    kin_mt, bev_mt = med([r[0] for r in rounds["kin_mt"]]), med([r[0] for r in rounds["bev_mt"]])
    kin_tr, reset_tr = med([r[0] for r in rounds["kin_traci"]]), med([r[1] for r in rounds["kin_traci"]])
    bev_tr = med([r[0] for r in rounds["bev_traci"]])
    rows = [
        ("raw libsumo simulationStep", raw["raw_steps_per_s"], "steps/s"),
        ("raw libsumo + ego moveTo + setSpeed + context", raw["raw_ego_moveto_steps_per_s"], "steps/s"),
        ("raw libsumo + ego moveToXY + setSpeed + context", raw["raw_ego_steps_per_s"], "steps/s"),
        ("DriveEnv.step kinematic, ego_placement=moveToXY (target >= 5000)", kin, "steps/s"),
        ("DriveEnv.step bev, ego_placement=moveToXY (target >= 2000)", bev, "steps/s"),
        ("DriveEnv.step kinematic, ego_placement=moveTo", kin_mt, "steps/s"),
        ("DriveEnv.step bev, ego_placement=moveTo", bev_mt, "steps/s"),
        ("reset: simulation.load", raw["reset_load_ms"], "ms"),
        ("reset: simulation.loadState", raw["reset_loadstate_ms"], "ms"),
        ("reset: remove + re-add vehicles", raw["reset_readd_ms"], "ms"),
        ("DriveEnv.reset kinematic (target <= 20)", reset_kin, "ms"),
        ("DriveEnv.reset bev", reset_bev, "ms"),
        ("traci: SumoSim + ego moveToXY + setSpeed + context", raw["raw_ego_traci_steps_per_s"], "steps/s"),
        ("traci: DriveEnv.step kinematic", kin_tr, "steps/s"),
        ("traci: DriveEnv.step bev", bev_tr, "steps/s"),
        ("traci: DriveEnv.reset kinematic", reset_tr, "ms"),
    ]
    print(f"medians of {args.repeats} interleaved rounds; scenario {args.scenario}, {args.steps} steps each, "
          f"episode of {len(actions)} expert actions, {os.cpu_count()} CPUs")
    for name, value, unit in rows:
        print(f"  {name:<52s} {value:10.1f} {unit}")
    print(f"  moveToXY / raw+moveToXY floor: kinematic {kin / raw['raw_ego_steps_per_s']:.2f}, "
          f"bev {bev / raw['raw_ego_steps_per_s']:.2f}")
    print(f"  moveTo variants / raw+moveTo floor: kinematic {kin_mt / raw['raw_ego_moveto_steps_per_s']:.2f}, "
          f"bev {bev_mt / raw['raw_ego_moveto_steps_per_s']:.2f}")
    print(f"  traci / libsumo steps/s: kinematic {kin_tr / kin:.2f}, bev {bev_tr / bev:.2f}, "
          f"SumoSim floor {raw['raw_ego_traci_steps_per_s'] / raw['raw_ego_steps_per_s']:.2f}")
    result = {"scenario": args.scenario, "steps": args.steps, "repeats": args.repeats,
              **{k: round(v, 3) for k, v in raw.items()},
              "kinematic_steps_per_s": round(kin, 1), "bev_steps_per_s": round(bev, 1),
              "kinematic_moveto_steps_per_s": round(kin_mt, 1), "bev_moveto_steps_per_s": round(bev_mt, 1),
              "reset_ms": round(reset_kin, 3), "reset_bev_ms": round(reset_bev, 3),
              "kinematic_traci_steps_per_s": round(kin_tr, 1), "bev_traci_steps_per_s": round(bev_tr, 1),
              "reset_traci_ms": round(reset_tr, 3), "traci_over_libsumo_kinematic": round(kin_tr / kin, 3),
              "traci_over_libsumo_bev": round(bev_tr / bev, 3)}
    probe = DriveEnv(args.scenario)  # the placement EnvConfig's default ("auto") gives this scenario
    default = probe.ego_placement
    probe.close()
    result.update(default_placement=default,
                  default_kinematic_steps_per_s=round(kin_mt if default == "moveTo" else kin, 1),
                  default_bev_steps_per_s=round(bev_mt if default == "moveTo" else bev, 1))
    print(f"  the default placement here: {default}: kinematic {result['default_kinematic_steps_per_s']:.1f} "
          f"steps/s (issue 22 target >= 10,000 on S0), bev {result['default_bev_steps_per_s']:.1f}")
    # Where a default step's time goes: SumoSim's floor (the same SUMO calls), the Python parts
    # alone, and the Python share measured in the loop (step time minus the floor).
    parts = step_parts(args.scenario, actions)
    step_us = 1e6 / result["default_kinematic_steps_per_s"]
    floor_us = 1e6 / (raw["raw_ego_moveto_steps_per_s"] if default == "moveTo" else raw["raw_ego_steps_per_s"])
    result.update(step_us=round(step_us, 1), sumo_floor_us=round(floor_us, 1),
                  python_in_loop_us=round(step_us - floor_us, 1),
                  python_parts_us={k: round(v, 2) for k, v in parts.items()},
                  python_parts_sum_us=round(sum(v for k, v in parts.items()
                                                if k not in ("vehicles_in_context", "observation_in_loop")), 1),
                  python_budget_for_10k_us=round(100.0 - floor_us, 1))
    print(f"  a default kinematic step: {step_us:.1f} us = SumoSim floor {floor_us:.1f} + Python "
          f"{step_us - floor_us:.1f} in the loop; 10,000 steps/s leaves Python {100.0 - floor_us:.1f} us")
    print("  Python parts alone (us): " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
          + f"; sum {result['python_parts_sum_us']:.1f}")
    if args.city:
        result.update(city_report(args, city_medians(args)))
    print(json.dumps(result))
    return 0


def city_medians(args: argparse.Namespace) -> dict[str, float]:
    actions, poses = expert_actions(args.city)
    rounds = [city_rounds(args.city, args.steps, actions, poses) for _ in range(args.repeats)]
    return {k: float(np.median([r[k] for r in rounds])) for k in rounds[0]} | {"city_episode_steps": len(actions)}


def city_report(args: argparse.Namespace, med: dict[str, float]) -> dict[str, float]:
    print(f"city scenario {args.city}: medians of {args.repeats} rounds, {args.steps} steps each "
          f"(seed-0 episode of {med['city_episode_steps']} expert actions, reset excluded)")
    for name, key, unit in (("raw libsumo simulationStep (SUMO drives the ego)", "city_raw_steps_per_s", "steps/s"),
                            ("SumoSim: ego moveToXY(keepRoute=1) + setSpeed + context", "city_sim_floor_steps_per_s",
                             "steps/s"),
                            ("DriveEnv.step kinematic (city-v1)", "city_kinematic_steps_per_s", "steps/s"),
                            ("DriveEnv.step bev (6 channels)", "city_bev_steps_per_s", "steps/s"),
                            ("DriveEnv.reset (load + warm-up)", "city_reset_ms", "ms")):
        print(f"  {name:<58s} {med[key]:10.1f} {unit}")
    print(f"  DriveEnv.step kinematic / raw: {med['city_kinematic_steps_per_s'] / med['city_raw_steps_per_s']:.2f}, "
          f"/ SumoSim floor: {med['city_kinematic_steps_per_s'] / med['city_sim_floor_steps_per_s']:.2f}")
    return {"city_scenario": args.city, **{k: round(v, 3) for k, v in med.items()},
            "city_kinematic_over_raw": round(med["city_kinematic_steps_per_s"] / med["city_raw_steps_per_s"], 3)}


def city_main(args: argparse.Namespace) -> int:
    result = city_report(args, city_medians(args))
    print(json.dumps({"steps": args.steps, "repeats": args.repeats, **result}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
