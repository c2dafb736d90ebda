"""AgentConfig.compile (--compile): where the option lives, that the compiled update computes what
the eager one does on the same draws, and that both runtimes train with it."""

import numpy as np
import pytest
import torch
import tyro
from agent_helpers import ACT_DIM, OBS_DIM, filled_replay, small_config

from hiril.agents import AgentConfig, make_agent
from hiril.agents.options import LearnConfig
from hiril.gate.config import GateConfig
from hiril.learner.service import LearnerConfig
from hiril.train.config import TrainConfig
from hiril.up.stack import UpConfig, child_args

ZENOH = "tcp/127.0.0.1:7447"


def test_compile_is_a_learning_side_option_that_hiril_up_hands_to_the_learner_alone():
    assert TrainConfig().agent_config().compile is LearnConfig.compile is AgentConfig.compile is False
    assert tyro.cli(TrainConfig, args=["--compile"]).agent_config().compile
    assert tyro.cli(LearnerConfig, args=["--zenoh", ZENOH, "--compile"]).agent_config().compile
    argv = dict(child_args(UpConfig(learn=LearnConfig(compile=True))))
    assert tyro.cli(LearnerConfig, args=argv["hiril.learner"]).agent_config().compile
    assert all("--compile" not in args for module, args in argv.items() if module != "hiril.learner")
    assert not GateConfig(zenoh=ZENOH).agent_config().compile  # acting processes never update


@pytest.mark.parametrize("module", ["hiril.train", "hiril.up"])
def test_compile_without_a_cpp_compiler_is_refused_at_start_up_saying_what_to_do(module, tmp_path):
    import os
    import subprocess
    import sys

    run = tmp_path / "run"
    env = {**os.environ, "CXX": str(tmp_path / "no-such-compiler")}  # inductor's compiler, not there
    p = subprocess.run([sys.executable, "-m", module, "--compile", "--episodes", "1", "--run-dir", str(run)],
                       capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 2, p.stdout[-2000:] + p.stderr[-2000:]
    assert "--compile needs a C++ compiler" in p.stderr and "drop --compile" in p.stderr
    assert not run.exists()  # refused before anything was written or started


@pytest.mark.slow  # each agent compiles two graphs (tens of seconds on a cold cache)
@pytest.mark.parametrize("name", ["hiril", "iarl"])
def test_a_compiled_update_gives_the_eager_updates_losses_gradients_and_weights(name):
    eager = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, 3))
    compiled = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, 3, compile=True))
    rb_e, rb_c = filled_replay(seed=4), filled_replay(seed=4)
    for step in range(6):  # three critic-only and three critic + actor updates (policy delay 2)
        a, b = eager.update(rb_e), compiled.update(rb_c)
        for field in ("critic_loss", "td_abs_mean", "q_mean", "target_mean", "critic_grad_norm", "priority_mean",
                      "actor_loss", "actor_grad_norm", "bc_loss"):
            x, y = getattr(a, field), getattr(b, field)
            assert (x is None) == (y is None), (step, field)
            if x is not None:
                assert y == pytest.approx(x, rel=1e-4, abs=1e-6), (step, field)
        assert (a.actor_loss is not None) == (step % 2 == 1)
    for net in ("actor", "critic", "actor_target", "critic_target"):
        for p, q in zip(getattr(eager, net).parameters(), getattr(compiled, net).parameters()):
            np.testing.assert_allclose(q.detach().numpy(), p.detach().numpy(), rtol=1e-4, atol=1e-5)
    # Both drew the same numbers from their generators: the streams stand at the same place.
    assert torch.equal(eager.gen_learn.get_state(), compiled.gen_learn.get_state())
    # The weights moved, so the comparison compared something.
    fresh = make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, 3))
    assert any(not torch.allclose(p, q) for p, q in zip(fresh.critic.parameters(), compiled.critic.parameters()))


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_both_runtimes_train_with_a_compiled_update(tmp_path):
    """--compile end to end: hiril.train (embedded) and hiril.up (its learner) compile, update and finish."""
    import json
    import math
    import subprocess
    import sys

    embedded, up = tmp_path / "embedded", tmp_path / "up"
    runs = {
        embedded: [sys.executable, "-m", "hiril.train", "--compile", "--episodes", "2", "--max-steps", "200",
                   "--learning-starts", "64", "--eval-every", "0", "--threads", "1", "--no-progress",
                   "--run-dir", str(embedded)],
        up: [sys.executable, "-m", "hiril.up", "--compile", "--workers", "1", "--operators", "1", "--episodes", "2",
             "--learning-starts", "64", "--listen", f"tcp/127.0.0.1:{_free_port()}", "--run", "compiled",
             "--run-dir", str(up), "--time-limit-s", "4", "--eval-every", "0", "--log-level", "INFO"],
    }
    for run, argv in runs.items():
        p = subprocess.run(argv, capture_output=True, text=True, timeout=560)
        assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
        assert json.loads((run / "config.json").read_text())["learn"]["compile"] is True
        stats = [json.loads(x) for x in (run / "train_stats.jsonl").read_text().splitlines()]
        last = stats[-1]
        updates = last.get("train/n_updates", last.get("train/updates", 0))
        assert updates > 0 and math.isfinite(last["train/critic_loss"]), last
        log = p.stderr if run is embedded else (run / "logs" / "learner.log").read_text()
        assert "compiling the update" in log
