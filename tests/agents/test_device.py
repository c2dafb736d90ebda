"""The learner's torch ``--device``: validated at start-up, the update's device moves, CPU tensors out.

This machine has no GPU, so the device-moving code runs here with ``device="cpu"`` given explicitly
(same code path: batches moved with ``torch.as_tensor(..., device=agent.device)``, td errors back with
``.cpu()``, checkpoints and weights blobs as CPU tensors), a GPU run's checkpoint is stood in for by a
CPU one whose recorded device says cuda, and an unavailable device must fail cleanly. The tests marked
``needs_cuda`` run where a GPU exists: a CUDA update equals the CPU one within float tolerance, and a
CUDA-trained checkpoint and weights blob load on the CPU.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import tyro
from agent_helpers import ACT_DIM, OBS_DIM, filled_replay, small_config

from hiril.agents import AgentConfig, agent_from_state, make_agent
from hiril.agents.base import DeviceError, check_device_name, require_device
from hiril.agents.options import AgentOptions, LearnConfig
from hiril.gate.config import GateConfig
from hiril.learner.service import LearnerConfig
from hiril.train.config import TrainConfig
from hiril.transport.weights import decode_policy, encode_policy
from hiril.up.stack import UpConfig, child_args

NAMES = ["hiril", "td3", "iarl", "hula"]
ZENOH = {"zenoh": "tcp/127.0.0.1:7447"}
no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA: the refusal cannot happen")
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


def _tensors(x):
    """Every tensor in a nested state dict."""
    if isinstance(x, torch.Tensor):
        yield x
    elif isinstance(x, dict):
        for v in x.values():
            yield from _tensors(v)
    elif isinstance(x, (list, tuple)):
        for v in x:
            yield from _tensors(v)


def _params(agent) -> list[torch.Tensor]:
    return [p.detach().cpu() for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
            for p in net.parameters()]


# -- names and availability ------------------------------------------------------------------

@pytest.mark.parametrize("name", ["cpu", "cuda", "cuda:0", "cuda:3", "mps"])
def test_the_device_names_the_agents_support_pass_the_form_check(name: str) -> None:
    assert check_device_name(name) == name
    assert LearnConfig(device=name).device == name  # the form only: availability is checked at start-up
    assert AgentConfig(device=name).device == name


@pytest.mark.parametrize("name", ["gpu", "CUDA", "cuda:", "cuda:x", "cuda0", "tpu", "", "meta"])
def test_a_device_name_of_another_form_is_refused_saying_the_forms(name: str) -> None:
    with pytest.raises(ValueError, match=r"--device must be cpu, cuda, cuda:N \(N the GPU's index\) or mps"):
        LearnConfig(device=name)
    with pytest.raises(ValueError, match="--device must be"):
        AgentConfig(device=name)


def test_cpu_is_always_available() -> None:
    assert require_device("cpu") == torch.device("cpu")


@no_cuda
def test_cuda_without_a_gpu_is_refused_saying_to_use_cpu() -> None:
    for name in ("cuda", "cuda:1"):
        with pytest.raises(DeviceError, match=rf"--device {name}: torch.cuda.is_available\(\) is False "
                                              r"\(.*\); use --device cpu"):
            require_device(name)
    with pytest.raises(DeviceError, match="use --device cpu"):  # a library user building an agent gets it too
        make_agent("td3", (OBS_DIM,), ACT_DIM, small_config("td3", device="cuda"))


@pytest.mark.skipif(torch.backends.mps.is_available(), reason="this machine has MPS")
def test_mps_where_it_is_not_available_is_refused_saying_to_use_cpu() -> None:
    with pytest.raises(DeviceError, match=r"--device mps: torch.backends.mps.is_available\(\) is False .*"
                                          r"use --device cpu"):
        require_device("mps")


@needs_cuda
def test_a_gpu_index_past_the_last_is_refused_naming_the_ones_there_are() -> None:
    n = torch.cuda.device_count()
    with pytest.raises(DeviceError, match=rf"this machine has {n} CUDA device\(s\), cuda:0 to cuda:{n - 1}"):
        require_device(f"cuda:{n}")


# -- where the option lives --------------------------------------------------------------------

def test_train_and_learner_take_device_from_learnconfig_and_the_gate_has_none() -> None:
    train = tyro.cli(TrainConfig, args=["--device", "cuda:1"])
    learner = tyro.cli(LearnerConfig, args=["--zenoh", ZENOH["zenoh"], "--device", "cuda:1"])
    assert train.learn.device == learner.learn.device == "cuda:1"
    assert train.agent_config().device == learner.agent_config().device == "cuda:1"
    assert TrainConfig().agent_config().device == LearnConfig.device == AgentConfig.device == "cpu"
    assert "device" not in {f.name for f in dataclasses.fields(AgentOptions)}  # acting processes never see it
    assert GateConfig(**ZENOH).agent_config().device == "cpu"
    with pytest.raises(SystemExit):  # tyro: an unknown option of the gate, exit 2
        tyro.cli(GateConfig, args=["--zenoh", ZENOH["zenoh"], "--device", "cuda"])


def test_up_hands_the_device_to_the_learner_alone() -> None:
    argv = dict(child_args(UpConfig(learn=LearnConfig(device="cuda"))))
    assert "--device" in argv["hiril.learner"] and tyro.cli(LearnerConfig, args=argv["hiril.learner"]) \
        .agent_config().device == "cuda"
    assert all("--device" not in args for module, args in argv.items() if module != "hiril.learner")
    assert tyro.cli(GateConfig, args=argv["hiril.gate"]).agent_config().device == "cpu"


# -- the device-moving code path, on the CPU --------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_an_explicit_cpu_device_moves_batches_and_updates_bit_identically(name: str) -> None:
    default, explicit, probe = (make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, seed=2, **kw))
                                for kw in ({}, {"device": "cpu"}, {"device": "cpu"}))
    assert explicit.device == torch.device("cpu") and explicit.config.device == "cpu"
    probe_buf = filled_replay(seed=1)
    batch, b = probe._sample(probe_buf, 16)  # the NumPy batch, moved to the agent's device
    assert all(t.device == probe.device for t in b.values())
    assert all(t.dtype in (torch.float32, torch.bool) for t in b.values())
    assert b["terminated"].dtype == torch.bool and b["obs"].shape == (16, OBS_DIM)
    td, k = probe._write_priorities(probe_buf, batch, torch.ones(16, device=probe.device))  # and back
    assert td.dtype == np.float64 and k.shape == (16,)
    buf_a, buf_b = filled_replay(seed=1), filled_replay(seed=1)
    for _ in range(4):  # critic and delayed actor steps
        assert default.update(buf_a).to_dict() == explicit.update(buf_b).to_dict()
    assert all(torch.equal(x, y) for x, y in zip(_params(default), _params(explicit)))


@pytest.mark.parametrize("name", NAMES)
def test_checkpoints_and_weights_blobs_hold_cpu_tensors(name: str) -> None:
    agent, buf = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, device="cpu")), filled_replay()
    for _ in range(2):
        agent.update(buf)
    state, policy = agent.state_dict(), agent.policy_state()
    assert state["rng"]["device"] == "cpu"
    assert all(t.device.type == "cpu" for t in _tensors(state))
    assert all(t.device.type == "cpu" for t in _tensors(policy))
    # Copies, not views of the live nets: a later update leaves the saved state as it was.
    before = [t.clone() for t in _tensors(policy)]
    agent.update(buf)
    assert all(torch.equal(a, b) for a, b in zip(before, _tensors(policy)))
    acting = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name))
    acting.load_policy_state(decode_policy(encode_policy(policy)))
    obs = np.random.default_rng(0).standard_normal((3, OBS_DIM)).astype(np.float32)
    agent.load_policy_state(policy)
    np.testing.assert_array_equal(acting.act(obs, explore=False), agent.act(obs, explore=False))


def _as_if_from_cuda(state: dict) -> dict:
    """A CPU agent's state as a CUDA learner's state_dict gives it: CPU tensors, config and rng naming
    cuda, the torch generators' states a CUDA generator's (16 bytes: seed and offset)."""
    state = dict(state, config=dict(state["config"], device="cuda"))
    cuda_gen = torch.zeros(16, dtype=torch.uint8)
    state["rng"] = dict(state["rng"], device="cuda", gen_act=cuda_gen, gen_learn=cuda_gen.clone())
    return state


@pytest.mark.parametrize("name", ["hiril", "td3"])
def test_a_gpu_runs_checkpoint_loads_and_trains_on_the_cpu(name: str, caplog: pytest.LogCaptureFixture) -> None:
    gpu_like, buf = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, seed=4)), filled_replay()
    for _ in range(3):
        gpu_like.update(buf)
    blob = io.BytesIO()
    torch.save(_as_if_from_cuda(gpu_like.state_dict()), blob)
    state = torch.load(io.BytesIO(blob.getvalue()), weights_only=True, map_location="cpu")
    with caplog.at_level(logging.WARNING, logger="hiril.agents.base"):
        cpu = agent_from_state(state, (OBS_DIM,), ACT_DIM)  # on the caller's device, not the checkpoint's
    assert cpu.device == torch.device("cpu") and cpu.config == gpu_like.config and cpu.n_updates == 3
    assert "from a cuda agent loaded on cpu" in caplog.text
    assert all(torch.equal(a, b) for a, b in zip(_params(cpu), _params(gpu_like)))
    fresh = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, seed=4))
    assert torch.equal(cpu.gen_learn.get_state(), fresh.gen_learn.get_state())  # kept its own seeding
    np.testing.assert_equal(cpu.rng_learn.bit_generator.state, gpu_like.rng_learn.bit_generator.state)
    stats = cpu.update(buf)
    assert np.isfinite(stats.critic_loss) and cpu.n_updates == 4


def test_a_same_device_checkpoint_still_restores_the_torch_generators() -> None:
    agent, buf = make_agent("hiril", (OBS_DIM,), ACT_DIM, small_config("hiril", seed=1)), filled_replay()
    agent.update(buf)
    state, buf_copy = agent.state_dict(), copy.deepcopy(buf)
    del state["rng"]["device"]  # a checkpoint written before --device: a CPU one
    rebuilt = agent_from_state(state, (OBS_DIM,), ACT_DIM)
    assert torch.equal(rebuilt.gen_learn.get_state(), agent.gen_learn.get_state())
    assert rebuilt.update(buf_copy).to_dict() == agent.update(buf).to_dict()


# -- the entry points --------------------------------------------------------------------------

def _run(args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout)


TINY = ["--algo", "td3", "--seed", "3", "--time-limit-s", "5", "--learning-starts", "16", "--max-steps", "40",
        "--eval-every", "0", "--no-progress", "--threads", "1", "--no-tensorboard"]


@no_cuda
def test_unavailable_devices_stop_train_learner_and_up_at_start_up(tmp_path: Path) -> None:
    out = _run(["hiril.train", *TINY, "--device", "cuda", "--run-dir", str(tmp_path / "run")])
    assert out.returncode == 2, out.stderr[-2000:]
    assert "hiril.train: --device cuda: torch.cuda.is_available() is False" in out.stderr
    assert "use --device cpu" in out.stderr and not (tmp_path / "run").exists()  # nothing written
    # The learner says so before it connects: no router is needed to see the refusal.
    out = _run(["hiril.learner", "--zenoh", "tcp/127.0.0.1:9", "--device", "cuda:0", "--run-dir",
                str(tmp_path / "dist"), "--no-tensorboard"], timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "hiril.learner: --device cuda:0: torch.cuda.is_available() is False" in out.stderr
    assert not (tmp_path / "dist").exists()
    # hiril.up too, before its router and children start (its run directory is not made).
    out = _run(["hiril.up", "--device", "cuda", "--run-dir", str(tmp_path / "up"), "--listen",
                "tcp/127.0.0.1:9"], timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "hiril.up: --device cuda: torch.cuda.is_available() is False" in out.stderr
    assert not (tmp_path / "up").exists()
    out = _run(["hiril.train", *TINY, "--device", "gpu", "--run-dir", str(tmp_path / "bad")])
    assert out.returncode == 2 and "--device must be cpu, cuda, cuda:N" in out.stdout + out.stderr


def test_train_device_cpu_runs_and_a_gpu_runs_checkpoint_resumes_with_device_cpu(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = _run(["hiril.train", *TINY, "--episodes", "1", "--device", "cpu", "--run-dir", str(run)])
    assert out.returncode == 0, out.stderr[-3000:]
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["learn"]["device"] == "cpu"
    last = run / "checkpoints" / "last.pt"
    state = torch.load(last, weights_only=False)
    assert state["agent"]["config"]["device"] == "cpu" and state["agent"]["counters"]["n_updates"] > 0
    # Made as a CUDA run's: config.json and the checkpoint say cuda.
    cfg["learn"]["device"] = "cuda"
    (run / "config.json").write_text(json.dumps(cfg))
    state["agent"] = _as_if_from_cuda(state["agent"])
    torch.save(state, last)
    if not torch.cuda.is_available():  # the run's own device is taken, and refused with what to do
        out = _run(["hiril.train", "--resume", str(run), "--episodes", "2", "--max-steps", "80", "--no-progress"])
        assert out.returncode == 2 and "use --device cpu" in out.stderr, out.stderr[-2000:]
    out = _run(["hiril.train", "--resume", str(run), "--episodes", "2", "--max-steps", "80", "--no-progress",
                "--device", "cpu"])
    assert out.returncode == 0, out.stderr[-3000:]
    resumed = torch.load(last, weights_only=False)
    assert resumed["agent"]["config"]["device"] == "cpu" and resumed["agent"]["rng"]["device"] == "cpu"
    assert resumed["agent"]["counters"]["n_updates"] > state["agent"]["counters"]["n_updates"]


# -- on a GPU, where there is one ---------------------------------------------------------------

@needs_cuda
def test_a_cuda_update_equals_the_cpu_update_within_float_tolerance() -> None:
    # TD3 without target smoothing draws nothing from the torch generators (whose streams differ
    # between devices): same init (drawn on the CPU), same replay draws, so only float rounding differs.
    agents = {d: make_agent("td3", (OBS_DIM,), ACT_DIM, small_config("td3", seed=5, device=d, target_noise=0.0))
              for d in ("cpu", "cuda")}
    bufs = {d: filled_replay(seed=2) for d in agents}
    for _ in range(2):  # a critic step, then critic + actor + Polyak
        s = {d: a.update(bufs[d]) for d, a in agents.items()}
        for field in ("critic_loss", "td_abs_mean", "q_mean", "priority_mean"):
            assert getattr(s["cuda"], field) == pytest.approx(getattr(s["cpu"], field), rel=1e-4, abs=1e-6), field
    assert s["cuda"].actor_loss == pytest.approx(s["cpu"].actor_loss, rel=1e-4, abs=1e-6)
    for a, b in zip(_params(agents["cuda"]), _params(agents["cpu"])):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


@needs_cuda
@pytest.mark.parametrize("name", NAMES)
def test_a_cuda_trained_checkpoint_and_weights_blob_load_on_the_cpu(name: str, tmp_path: Path) -> None:
    gpu, buf = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, device="cuda")), filled_replay()
    for _ in range(4):
        assert np.isfinite(gpu.update(buf).critic_loss)
    assert all(p.device.type == "cuda" for p in gpu.critic.parameters())
    torch.save(gpu.state_dict(), tmp_path / "last.pt")
    state = torch.load(tmp_path / "last.pt", weights_only=True)
    assert all(t.device.type == "cpu" for t in _tensors(state)) and state["rng"]["device"] == "cuda"
    cpu = agent_from_state(state, (OBS_DIM,), ACT_DIM)
    assert cpu.device.type == "cpu" and all(torch.equal(a, b) for a, b in zip(_params(cpu), _params(gpu)))
    assert np.isfinite(cpu.update(buf).critic_loss)
    back = agent_from_state(state, (OBS_DIM,), ACT_DIM, device="cuda")  # and on to a GPU again, generators too
    assert torch.equal(back.gen_learn.get_state(), gpu.gen_learn.get_state())
    gate = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name))
    gate.load_policy_state(decode_policy(encode_policy(gpu.policy_state())))
    obs = np.random.default_rng(1).standard_normal((5, OBS_DIM)).astype(np.float32)
    np.testing.assert_allclose(gate.act(obs, explore=False), gpu.act(obs, explore=False), rtol=1e-4, atol=1e-5)
