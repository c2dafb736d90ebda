"""SUMO backends (EnvConfig.backend): libsumo and traci give the same trajectories, several envs
live in one process ("auto": libsumo for the first, traci for the rest), so gymnasium's check_env
with default arguments and SyncVectorEnv work; a closed traci env leaves no sumo process."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hiril.env import DriveEnv, EnvConfig, sumo_sim
from hiril.env.scenario import load_scenario
from hiril.operators.expert import ExpertDriver


def _sumo_children() -> set[int]:
    """Pids of this process's live children named sumo (Linux /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:  # exited while we looked
            continue
        comm, rest = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:].split()
        if comm == "sumo" and int(rest[1]) == os.getpid() and rest[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def _episode(env: DriveEnv, seed: int, actions: np.ndarray | None) -> list:
    """Everything the env returns over one episode (fixed actions, or the expert's when None), then the scene."""
    obs, info = env.reset(seed=seed)
    expert = ExpertDriver()
    expert.reset(seed)
    out: list = [(obs, info)]
    for k in range(len(actions) if actions is not None else 400):
        action = actions[k] if actions is not None else expert.act(env.scene())
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    out.append(env.scene())
    return out


def _assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a[:-1], b[:-1]):
        np.testing.assert_array_equal(x[0], y[0])  # exact: traci sends doubles as 8-byte IEEE values
        assert x[1:] == y[1:]
    assert a[-1] == b[-1]


@pytest.mark.timeout(60)
def test_same_seed_same_trajectory_on_libsumo_and_traci(make_env):
    lib = make_env("s5", backend="libsumo")
    tra = make_env("s5", backend="traci")
    assert (lib.backend, tra.backend) == ("libsumo", "traci")
    rng = np.random.default_rng(0)
    actions = np.stack([rng.uniform(-0.15, 0.15, 60), rng.uniform(-0.5, 1.0, 60)], axis=1).astype(np.float32)
    fixed = _episode(lib, 9, actions)
    _assert_same(fixed, _episode(tra, 9, actions))
    assert len(fixed) == 62 and len(fixed[-1].others) > 0  # 60 steps in traffic, not an early end
    expert = _episode(lib, 4, None)
    _assert_same(expert, _episode(tra, 4, None))
    assert expert[-2][-1]["goal_reached"]  # the expert's whole episode, to the goal


@pytest.mark.timeout(60)
def test_check_env_with_default_arguments():
    env = gym.make("hiril/Drive-S0-v0")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)  # its render and close checks make two more envs while this one is live
        assert [str(w.message) for w in caught] == []
        assert env.unwrapped.backend == "libsumo"
    finally:
        env.close()


def _make_s0() -> gym.Env:
    return gym.make("hiril/Drive-S0-v0")


@pytest.mark.timeout(60)
def test_sync_vector_env_of_four_in_one_process():
    venv = gym.vector.SyncVectorEnv([_make_s0] * 4)
    try:
        assert venv.get_attr("backend") == ("libsumo", "traci", "traci", "traci")
        actions = np.tile(np.array([0.02, 0.4], np.float32), (4, 1))

        def run(seeds: list[int]) -> np.ndarray:
            obs, _ = venv.reset(seed=seeds)
            frames = [obs]
            for _ in range(25):
                obs, reward, terminated, truncated, _ = venv.step(actions)
                assert not (terminated.any() or truncated.any()) and np.all(reward > 0)
                frames.append(obs)
            return np.stack(frames, axis=1)  # env x step x obs

        distinct = run([1, 2, 3, 4])
        assert all(not np.array_equal(distinct[i], distinct[j]) for i in range(4) for j in range(i + 1, 4))
        same = run([7, 7, 7, 7])
        for i in range(1, 4):
            np.testing.assert_array_equal(same[0], same[i])  # libsumo env 0 and traci envs 1-3 agree
    finally:
        venv.close()
    assert _sumo_children() == set()


def test_libsumo_twice_raises_clear_error_and_close_frees_it(make_env):
    first = make_env("s1", backend="libsumo")
    with pytest.raises(RuntimeError, match=r"backend='traci' or 'auto'"):
        DriveEnv("s0", backend="libsumo")
    assert make_env("s0").backend == "traci"  # auto, while libsumo is taken
    first.close()
    again = make_env("s0", backend="libsumo")
    again.reset(seed=0)
    assert make_env("s0").backend == "traci"
    again.close()
    assert make_env("s0").backend == "libsumo"  # auto takes the freed slot


@pytest.mark.timeout(30)
def test_closed_traci_env_leaves_no_sumo_process():
    before = _sumo_children()
    env = DriveEnv("s0", backend="traci")
    started = _sumo_children() - before
    assert len(started) == 1
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    env.close()
    (pid,) = started
    assert not Path(f"/proc/{pid}").exists()  # exited and reaped, no zombie
    assert _sumo_children() == before
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)
    crashed = DriveEnv("s0", backend="traci")  # its sumo dies under it: close still cleans up
    (pid,) = _sumo_children() - before
    os.kill(pid, signal.SIGKILL)
    crashed.close()
    assert not Path(f"/proc/{pid}").exists() and _sumo_children() == before


def test_traci_backend_needs_no_sumo_home_and_no_libsumo():
    code = ("import os, sys, numpy as np\n"
            "from hiril.env import DriveEnv, EnvConfig\n"
            "env = DriveEnv('s0', config=EnvConfig(backend='traci'))\n"
            "env.reset(seed=0)\n"
            "env.step(np.zeros(2))\n"
            "env.close()\n"
            "assert 'libsumo' not in sys.modules, 'traci backend imported libsumo'\n"
            "assert 'SUMO_HOME' not in os.environ, 'SUMO_HOME was set in this process'\n")
    env = {k: v for k, v in os.environ.items() if k != "SUMO_HOME"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match=r"EnvConfig.backend must be one of \('auto', 'libsumo', 'traci'\)"):
        EnvConfig(backend="sumo-gui")
    with pytest.raises(ValueError, match="EnvConfig.backend"):
        DriveEnv("s0", backend="libtraci")


@pytest.mark.timeout(30)
def test_traci_start_retries_a_taken_port_and_reports_sumo_errors(monkeypatch):
    spec = load_scenario("s0")
    with socket.socket() as taken, monkeypatch.context() as patch:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        ports = iter([taken.getsockname()[1], sumo_sim._free_loopback_port()])
        patch.setattr(sumo_sim, "_free_loopback_port", lambda: next(ports))
        conn, proc, stderr = sumo_sim.start_traci(sumo_sim.sumo_command(spec, 0.1), "test-retry", timeout_s=2)
    try:
        # the first port's listener never answers TraCI; sumo could not bind it and exited; the second is sumo
        assert conn.simulation.getTime() == 0.0 and next(ports, None) is None
    finally:
        conn.close(wait=False)
        proc.wait(timeout=10)
        stderr.close()
    with pytest.raises(RuntimeError, match=r"sumo exited with status 1 .*not accessible"):
        sumo_sim.start_traci(["sumo", "-n", "/nonexistent/road.net.xml"], "test-bad-net")
