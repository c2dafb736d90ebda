"""One source for every default: the library dataclasses; every entry point nests or references them.

Walks the fields of every entry point's config (hiril.train, hiril.gate, hiril.learner, hiril.sim,
hiril.up, hiril.experiments.compare) and fails when a default differs from the library's, when
hiril.up would start a child with other options than its own, or when compose.yaml overrides a
method option.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tyro

from hiril.agents import CONFIGS
from hiril.agents.base import AgentConfig
from hiril.agents.options import AgentOptions, LearnConfig, applies_to
from hiril.env.drive_env import EnvConfig
from hiril.env.training_view import ViewConfig
from hiril.experiments.compare import CompareConfig
from hiril.gate.intervention import InterventionConfig
from hiril.gate.service import GateConfig
from hiril.learner.service import LearnerConfig
from hiril.replay.buffer import ReplayConfig
from hiril.sim.worker import SimConfig
from hiril.train.config import TrainConfig
from hiril.up.stack import UpConfig, child_args

ROOT = Path(__file__).resolve().parents[1]
ZENOH = {"zenoh": "tcp/127.0.0.1:7447"}
ENTRY_POINTS = {"hiril.train": TrainConfig(), "hiril.gate": GateConfig(**ZENOH),
                "hiril.learner": LearnerConfig(**ZENOH), "hiril.sim": SimConfig(**ZENOH), "hiril.up": UpConfig(),
                "hiril.experiments.compare": CompareConfig(out=Path("x"))}
LIBRARY = (InterventionConfig, AgentOptions, ViewConfig, LearnConfig, ReplayConfig, EnvConfig, AgentConfig)
"""The library dataclasses that own the method's defaults."""


def _library_defaults() -> dict[str, object]:
    out: dict[str, object] = {}
    for cls in LIBRARY:
        for f in dataclasses.fields(cls()):
            out.setdefault(f.name, getattr(cls(), f.name))
    return out


def _walk(obj: object, prefix: str = ""):
    """(dotted name, value, dataclass the value belongs to) of every field, nested ones included."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        yield prefix + f.name, v, type(obj)
        if dataclasses.is_dataclass(v):
            yield from _walk(v, prefix + f.name + ".")


# Fields of an entry point that share a library name but mean something else there.
NOT_THE_LIBRARYS = {("hiril.sim", "time_limit_s"), ("hiril.up", "time_limit_s"), ("hiril.train", "time_limit_s"),
                    ("hiril.learner", "seed"), ("hiril.gate", "seed"), ("hiril.sim", "seed"), ("hiril.train", "seed"),
                    ("hiril.up", "seed"), ("hiril.experiments.compare", "seeds")}


@pytest.mark.parametrize("entry", sorted(ENTRY_POINTS))
def test_every_default_of_an_entry_point_is_the_librarys(entry: str) -> None:
    lib = _library_defaults()
    cfg = ENTRY_POINTS[entry]
    checked = 0
    for name, value, owner in _walk(cfg):
        leaf = name.rsplit(".", 1)[-1]
        if owner in LIBRARY or (entry, leaf) in NOT_THE_LIBRARYS or leaf not in lib:
            continue
        checked += 1
        flag = "--" + leaf.replace("_", "-")
        assert value == lib[leaf], f"{entry} {flag} defaults to {value!r}, the library to {lib[leaf]!r}"
    for name, value, _ in _walk(cfg):
        if dataclasses.is_dataclass(value) and type(value) in LIBRARY:
            checked += 1
            assert value == type(value)(), f"{entry} {name} is not {type(value).__name__}'s defaults"
    assert entry == "hiril.experiments.compare" or checked > 0


def test_the_agent_options_are_each_algorithms_own_defaults() -> None:
    for f in dataclasses.fields(AgentOptions):
        algos = applies_to(f.name)
        assert algos, f"AgentOptions.{f.name} applies to no algorithm"
        for algo in algos:
            cfg = CONFIGS[algo]()
            own = getattr(cfg.biqn, f.name) if f.name in ("kappa", "kl_weight") else getattr(cfg, f.name)
            if f.default is not None:
                assert own == f.default, f"{algo}'s {f.name} is {own!r}, AgentOptions says {f.default!r}"


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_train_gate_learner_and_up_build_the_same_agent(algo: str) -> None:
    library = CONFIGS[algo](seed=3)
    up = UpConfig(algo=algo, seed=3)
    built = {"train": TrainConfig(algo=algo, seed=3).agent_config(),
             "gate": GateConfig(**ZENOH, algo=algo, seed=3).agent_config(),
             "learner": LearnerConfig(**ZENOH, algo=algo, seed=3).agent_config()}
    for module, argv in child_args(up)[:2]:  # what hiril.up really starts, parsed as the child parses it
        cls = LearnerConfig if module == "hiril.learner" else GateConfig
        built[f"up -> {module}"] = tyro.cli(cls, args=argv).agent_config()
    for who, cfg in built.items():
        assert cfg == library, f"{who} builds {cfg}, not the library's {library}"


def test_up_hands_its_options_to_the_gate_learner_and_workers_unchanged() -> None:
    up = UpConfig(intervention=InterventionConfig(tau_risk=0.2, threshold="fixed", min_hold_steps=3, shaping=False,
                                                takeover_score="random"),
                  agent=AgentOptions(bc_weight=7.0, rd_scale=None, du_mode="epistemic"),
                  learn=LearnConfig(learning_starts=99, updates_per_step=0.5),
                  view=ViewConfig(sensor_range=None, obs_noise=0.01), utd_slack=None, episodes=12, tensorboard=False,
                  demos="hiril/s0-expert-v0", demos_path=Path("data"))
    argv = dict(child_args(up))
    gate = tyro.cli(GateConfig, args=argv["hiril.gate"])
    learner = tyro.cli(LearnerConfig, args=argv["hiril.learner"])
    sim = tyro.cli(SimConfig, args=argv["hiril.sim"])
    assert gate.intervention == up.intervention and gate.agent == up.agent
    assert learner.agent == up.agent and learner.learn == up.learn
    assert learner.utd_slack is None and learner.episodes == 12 and learner.scenario == up.scenario
    assert "--no-tensorboard" in argv["hiril.learner"] and learner.tensorboard is False
    assert (learner.demos, learner.demos_path) == ("hiril/s0-expert-v0", Path("data"))  # --demos is the learner's
    assert sim.view == up.view
    assert up.train_config().intervention == up.intervention  # config.json of the run says the same


RUN_DIRECTORY = ("eval_every", "eval_episodes", "eval_seed", "tensorboard", "demos", "demos_path")
"""hiril.train's options of what goes into a run directory and of --demos, which hiril.learner and hiril.up
reference."""


@pytest.mark.parametrize("entry", ["hiril.learner", "hiril.up"])
def test_the_run_directory_options_default_to_hiril_trains(entry: str) -> None:
    cfg, train = ENTRY_POINTS[entry], TrainConfig()
    names = [n for n in RUN_DIRECTORY if hasattr(cfg, n)]
    assert "tensorboard" in names and "eval_every" in names and "demos" in names
    for name in names:
        assert getattr(cfg, name) == getattr(train, name), f"{entry} --{name.replace('_', '-')} is not hiril.train's"
    run_json = cfg.run_config() if entry == "hiril.learner" else cfg.train_config().__dict__
    assert all(run_json[n] == getattr(cfg, n) for n in names), "config.json records the run directory's options"


def test_an_option_the_algorithm_lacks_is_refused_not_ignored(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"--algo hula has no option --bc-weight \(applies to hiril, iarl\)"):
        TrainConfig(algo="hula", agent=AgentOptions(bc_weight=5.0))
    with pytest.raises(ValueError, match="--algo td3 has no option --du-mode"):
        GateConfig(**ZENOH, algo="td3", agent=AgentOptions(du_mode="aleatoric"))
    out = subprocess.run([sys.executable, "-m", "hiril.train", "--algo", "td3", "--target-drop", "3", "--episodes", "1",
                          "--max-steps", "1", "--run-dir", str(tmp_path / "run"), "--no-progress"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "has no option --target-drop" in out.stdout + out.stderr


def test_compose_sets_no_method_option() -> None:
    text = "\n".join(x.split("#", 1)[0] for x in (ROOT / "compose.yaml").read_text().splitlines())
    method = {f.name.replace("_", "-") for cls in (InterventionConfig, AgentOptions, LearnConfig, ViewConfig)
              for f in dataclasses.fields(cls)}
    flags = set(re.findall(r'"--(?:no-)?([a-z][a-z0-9-]*)"', text))
    assert flags, "compose.yaml's commands were not found"
    assert not flags & method, f"compose.yaml overrides the library's {sorted(flags & method)}"


def test_a_config_json_of_an_earlier_run_with_flat_options_loads() -> None:
    from hiril.train.config import config_from_json

    old = {"algo": "hiril", "seed": 2, "tau_risk": 0.3, "threshold": "fixed", "bc_weight": 50.0,
           "sensor_range": [0, 30], "learning_starts": 100, "updates_per_step": 1, "replay": {"capacity": 1000},
           "gone_option": 1}
    cfg = config_from_json(old)
    assert cfg.intervention == InterventionConfig(tau_risk=0.3, threshold="fixed")
    assert cfg.agent == AgentOptions(bc_weight=50.0) and cfg.view == ViewConfig(sensor_range=(0.0, 30.0))
    assert cfg.learn == LearnConfig(learning_starts=100) and cfg.replay.capacity == 1000
