"""Service configs refuse bad input with a message that says what to fix; ids are unique."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hiril.agents.options import AgentOptions
from hiril.env.training_view import ViewConfig
from hiril.gate.service import GateConfig
from hiril.learner.service import LearnerConfig
from hiril.sim.worker import SimConfig, episode_seed
from hiril.station.service import OperatorConfig
from hiril.transport.service import default_id
from hiril.up.stack import UpConfig, child_args


@pytest.mark.parametrize(("make", "match"), [
    (lambda: GateConfig(zenoh="localhost"), "PROTO/HOST:PORT"),
    (lambda: GateConfig(run="a/b"), "valid key chunk"),
    (lambda: GateConfig(algo="ppo"), "algo must be one of"),
    (lambda: GateConfig(algo="hula", agent=AgentOptions(bc_weight=5.0)), "--algo hula has no option --bc-weight"),
    (lambda: GateConfig(max_wait_s=-1.0), "max_wait_s"),
    (lambda: GateConfig(hold_mb=0.0, hold_dir=Path("/tmp/h")), "--hold-dir spools what the gate holds"),
    (lambda: GateConfig(hold_mb=-1.0), "--hold-mb, --hold-grace-s and --resend-s must be >= 0"),
    (lambda: SimConfig(view=ViewConfig(obs_noise=-0.5)), "obs_noise must be >= 0"),
    (lambda: SimConfig(worker_id="sim 0"), "--worker-id"),
    (lambda: SimConfig(obs="rgb"), "--obs"),
    (lambda: OperatorConfig(model="pro"), "--model must be one of"),
    (lambda: OperatorConfig(input_hz=5.0), ">= 20"),
    (lambda: LearnerConfig(publish_every=0), "--publish-every"),
    (lambda: LearnerConfig(log_level="LOUD"), "log_level"),
    (lambda: UpConfig(workers=0), "--workers"),
    (lambda: SimConfig(zenoh_mode="router"), "--zenoh-mode must be one of client, peer"),
    (lambda: GateConfig(zenoh_listen="tcp/127.0.0.1:0"), "for --zenoh-mode peer"),
    (lambda: GateConfig(zenoh_mode="peer", zenoh_listen="127.0.0.1:0"), "listen endpoint"),
    (lambda: UpConfig(zenoh_mode="mesh"), "--zenoh-mode"),
    (lambda: GateConfig(spin_us=-1.0), "--spin-us must be >= 0"),
    (lambda: SimConfig(spin_us=float("nan")), "--spin-us must be >= 0"),
    (lambda: UpConfig(spin_us=float("inf")), "--spin-us must be >= 0"),
])
def test_bad_config_values_are_refused_with_a_fix(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_default_ids_are_valid_key_chunks_unique_per_process() -> None:
    ident = default_id("sim")
    assert re.fullmatch(r"sim-[A-Za-z0-9_.\-]+-\d+", ident) and ident.endswith(f"-{os.getpid()}")
    other = subprocess.run([sys.executable, "-c",
                            "from hiril.transport.service import default_id; print(default_id('sim'))"],
                           capture_output=True, text=True, timeout=60, check=True).stdout.strip()
    assert other != ident


def test_episode_seeds_follow_the_embedded_trainer() -> None:
    assert episode_seed(2, 5) == 2 * 100_003 + 5


def test_up_starts_one_learner_one_gate_and_the_requested_workers_and_stations() -> None:
    args = child_args(UpConfig(workers=3, operators=2, listen="tcp/127.0.0.1:9999"))
    mods = [m for m, _ in args]
    assert mods == ["hiril.learner", "hiril.gate"] + ["hiril.sim"] * 3 + ["hiril.operator"] * 2
    assert all(a[a.index("--zenoh") + 1] == "tcp/127.0.0.1:9999" for _, a in args)
    assert all(a[a.index("--zenoh-mode") + 1] == "peer" for _, a in args)  # one machine: direct links
    assert len({a[a.index("--worker-id") + 1] for m, a in args if m == "hiril.sim"}) == 3
    gate = dict(args)["hiril.gate"]  # what the gate holds for an absent learner is spooled in the run dir
    assert Path(gate[gate.index("--hold-dir") + 1]) == UpConfig().run_dir / "gate"


def test_up_passes_spin_to_the_gate_and_the_workers_only() -> None:
    off = child_args(UpConfig(workers=2, operators=1))
    assert not any("--spin-us" in a for _, a in off)  # default: every service sleeps while it waits
    on = child_args(UpConfig(workers=2, operators=1, spin_us=1500.0))
    assert {m for m, a in on if "--spin-us" in a} == {"hiril.gate", "hiril.sim"}
    assert all(a[a.index("--spin-us") + 1] == "1500.0" for _, a in on if "--spin-us" in a)


def test_cli_rejects_a_bad_endpoint_with_exit_2() -> None:
    p = subprocess.run([sys.executable, "-m", "hiril.sim", "--zenoh", "localhost:7447"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and "PROTO/HOST:PORT" in p.stdout + p.stderr
