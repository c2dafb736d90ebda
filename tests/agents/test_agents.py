"""Every agent: acting, risk, update changes params, determinism, checkpoint round trip, ablations."""

import copy
import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from agent_helpers import ACT_DIM, OBS_DIM, filled_replay, small_config

from hiril.agents import AGENTS, Agent, HiRILConfig, HULAConfig, agent_from_state, make_agent
from hiril.replay import ReplayConfig, td_priority, tdrd_priority
from hiril.risk import DUMode

NAMES = ["hiril", "td3", "iarl", "hula"]


def _agent(name, seed=0, **kw):
    return make_agent(name, (OBS_DIM,), ACT_DIM, small_config(name, seed, **kw))


def _params(agent):
    return [p.detach().clone() for m in (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
            for p in m.parameters()]


@pytest.mark.parametrize("name", NAMES)
def test_act_shapes_range_and_exploration_schedule(name):
    agent = _agent(name)
    assert isinstance(agent, Agent) and agent.name == name
    obs = np.random.default_rng(0).standard_normal((5, OBS_DIM)).astype(np.float32)
    greedy = agent.act(obs, explore=False)
    assert greedy.shape == (5, ACT_DIM) and greedy.dtype == np.float32 and np.all(np.abs(greedy) <= 1)
    assert agent.env_steps == 0  # greedy calls do not advance the schedule
    noisy = agent.act(obs, explore=True)
    assert np.all(np.abs(noisy) <= 1) and not np.allclose(noisy, greedy)
    assert agent.env_steps == 5 and agent.exploration_std() == pytest.approx(1.0 + 0.05 * (0.05 - 1.0))
    agent.env_steps = 10_000
    late = agent.act(obs, explore=True)
    assert np.abs(late - greedy).max() < 0.5  # std 0.05 at the end of the decay
    with pytest.raises(ValueError, match="obs must be"):
        agent.act(obs[:, :2], explore=False)


@pytest.mark.parametrize("name", NAMES)
def test_risk_is_du_for_hiril_variance_for_hula_none_otherwise(name):
    agent = _agent(name)
    obs = np.random.default_rng(1).standard_normal((6, OBS_DIM)).astype(np.float32)
    r = agent.risk(obs, agent.act(obs, explore=False))
    if name in ("td3", "iarl"):
        assert r is None
    else:
        assert r.shape == (6,) and r.dtype == np.float64 and np.all(np.isfinite(r)) and np.all(r >= -1e-6)
        with pytest.raises(ValueError, match="act must be"):
            agent.risk(obs, np.zeros((6, ACT_DIM + 1)))


def test_hiril_du_modes_differ_and_dual_is_their_sum():
    obs = np.random.default_rng(2).standard_normal((16, OBS_DIM)).astype(np.float32)
    act = np.random.default_rng(3).uniform(-1, 1, (16, ACT_DIM)).astype(np.float32)
    out = {m: _agent("hiril", du_mode=m).risk(obs, act) for m in ("dual", "epistemic", "aleatoric")}
    # Same seed -> same nets and same theta/tau draws, so the ANOVA split adds up exactly.
    np.testing.assert_allclose(out["dual"], out["epistemic"] + out["aleatoric"], rtol=1e-4, atol=1e-7)
    assert not np.allclose(out["epistemic"], out["aleatoric"])


@pytest.mark.parametrize("name", NAMES)
def test_update_changes_params_and_priorities(name):
    agent, buf = _agent(name), filled_replay()
    before = _params(agent)
    leaves_before = buf.sampler.tree.leaves()
    s1 = agent.update(buf)
    assert s1.actor_loss is None and s1.n_updates == 1  # policy delay 2
    actor_mid = [p.detach().clone() for p in agent.actor.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(actor_mid, before[: len(actor_mid)]))
    s2 = agent.update(buf)
    assert s2.actor_loss is not None and np.isfinite(s2.critic_loss) and s2.actor_grad_norm > 0
    after = _params(agent)
    changed = [not torch.equal(a, b) for a, b in zip(before, after)]
    n_a = len(list(agent.actor.parameters()))
    assert any(changed[:n_a]), "actor did not change"
    assert any(changed[n_a:]), "critic / targets did not change"
    assert not np.array_equal(buf.sampler.tree.leaves(), leaves_before)
    d = s2.to_dict()
    assert d["train/n_updates"] == 2.0 and all(k.startswith("train/") for k in d)
    if name in ("hiril", "iarl"):
        assert s2.bc_loss is not None and s2.bc_loss >= 0
    else:
        assert s2.bc_loss is None


@pytest.mark.parametrize("name", NAMES)
def test_update_is_deterministic_under_a_seed(name):
    def run(seed):
        agent, buf = _agent(name, seed=seed), filled_replay()
        stats = [agent.update(buf) for _ in range(6)]
        return _params(agent), buf.sampler.tree.leaves(), [s.critic_loss for s in stats]

    def eager(seed):  # the optimizers built with the agent, as before they were built on first use
        agent, buf = _agent(name, seed=seed), filled_replay()
        assert agent.actor_opt is not None and agent.critic_opt is not None
        return [agent.update(buf).critic_loss for _ in range(6)]

    (p1, l1, c1), (p2, l2, c2), (p3, _, _) = run(0), run(0), run(1)
    assert all(torch.equal(a, b) for a, b in zip(p1, p2))
    np.testing.assert_array_equal(l1, l2)
    assert c1 == c2
    assert not all(torch.equal(a, b) for a, b in zip(p1, p3))  # the seed matters
    assert eager(0) == c1  # when Adam is built changes nothing (its state starts empty)


@pytest.mark.parametrize("name", NAMES)
def test_state_dict_round_trip_resumes_identically(name):
    agent, buf = _agent(name), filled_replay()
    for _ in range(3):
        agent.update(buf)
    agent.act(np.zeros((2, OBS_DIM), np.float32), explore=True)
    saved_agent, saved_buf = agent.state_dict(), copy.deepcopy(buf.state_dict())
    obs = np.random.default_rng(4).standard_normal((3, OBS_DIM)).astype(np.float32)
    cont = [agent.update(buf).critic_loss for _ in range(3)], agent.act(obs, explore=True)
    ref = _params(agent)

    blob = io.BytesIO()
    torch.save(saved_agent, blob)  # a real checkpoint file round trip, loadable with weights_only
    blob.seek(0)
    fresh, fresh_buf = _agent(name, seed=123), filled_replay(seed=9)  # different init and data, overwritten
    fresh.load_state_dict(torch.load(blob, weights_only=True))
    fresh_buf.load_state_dict(saved_buf)
    assert fresh.env_steps == 2 and fresh.n_updates == 3
    resumed = [fresh.update(fresh_buf).critic_loss for _ in range(3)], fresh.act(obs, explore=True)
    assert resumed[0] == cont[0]
    np.testing.assert_array_equal(resumed[1], cont[1])
    assert all(torch.equal(a, b) for a, b in zip(ref, _params(fresh)))
    rebuilt = agent_from_state(torch.load(io.BytesIO(blob.getvalue()), weights_only=True), (OBS_DIM,), ACT_DIM)
    assert rebuilt.config == agent.config and rebuilt.n_updates == 3
    other = next(n for n in NAMES if n != name)
    with pytest.raises(ValueError, match="state is for agent"):
        _agent(other).load_state_dict(saved_agent)


@pytest.mark.parametrize("name", NAMES)
def test_policy_state_lets_an_actor_side_copy_act_and_score_the_same(name):
    learner, buf = _agent(name), filled_replay()
    for _ in range(4):
        learner.update(buf)
    ps = learner.policy_state()
    assert ("critic" in ps) == (name in ("hiril", "hula")) and "actor_opt" not in ps
    actor_side = _agent(name, seed=77)
    actor_side.load_policy_state(ps)
    obs = np.random.default_rng(5).standard_normal((4, OBS_DIM)).astype(np.float32)
    np.testing.assert_array_equal(actor_side.act(obs, False), learner.act(obs, False))
    actor_side.act(obs, True)
    assert not actor_side._opts  # acting builds no optimizer
    if name in ("hiril", "hula"):
        a = learner.act(obs, False)
        actor_side.gen_act.set_state(learner.gen_act.get_state())  # the torch path's draws
        actor_side.rng_fast.bit_generator.state = learner.rng_fast.bit_generator.state  # the NumPy path's
        np.testing.assert_array_equal(actor_side.risk(obs, a), learner.risk(obs, a))
        with pytest.raises(ValueError, match="lacks the critic"):
            actor_side.load_policy_state({k: v for k, v in ps.items() if k != "critic"})


def test_an_acting_side_agent_does_not_import_the_compiler(tmp_path):
    """Building an agent, loading a learner's policy state or a checkpoint, acting and scoring risk
    (what the gate, a local worker and hiril.evaluate do) leave torch._dynamo unimported: an
    optimizer would import it, which took 1.5-3 s of a worker's start-up on the development VM. A
    checkpoint's optimizer state waits for the optimizer and is in it once it is built."""
    learner, buf = _agent("hiril"), filled_replay()
    learner.update(buf)
    torch.save({"agent": learner.state_dict(), "policy": learner.policy_state()}, tmp_path / "ckpt.pt")
    code = (
        "import sys, numpy as np, torch\n"
        "from agent_helpers import small_config\n"
        "from hiril.agents import agent_from_state, make_agent\n"
        f"ck = torch.load({str(tmp_path / 'ckpt.pt')!r}, weights_only=True)\n"
        f"a = make_agent('hiril', ({OBS_DIM},), {ACT_DIM}, small_config('hiril', 1))\n"
        "a.load_policy_state(ck['policy'])\n"
        f"b = agent_from_state(ck['agent'], ({OBS_DIM},), {ACT_DIM})\n"
        f"o = np.zeros((3, {OBS_DIM}), np.float32)\n"
        "a.risk(o, a.act(o, explore=True)); b.risk(o, b.act(o, explore=True))\n"
        "print('torch._dynamo' in sys.modules)\n"
        "print(len(b.critic_opt.state) > 0, 'torch._dynamo' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent),
                                                                          os.environ.get("PYTHONPATH", "")])})
    assert out.stdout.split() == ["False", "True", "True"]  # then the checkpoint's Adam state, and the import


def test_hiril_priorities_are_tdrd_eq28_and_ablation_is_eq27():
    td = np.array([0.5, -0.2])
    agent, buf = _agent("hiril"), filled_replay()
    b = buf.sample(2, np.random.default_rng(0))
    b = b._replace(delta=np.array([True, False]), du_rl=np.array([2.0, 2.0], np.float32),
                   du_h=np.array([0.5, 0.0], np.float32))
    # Default: the scale-free RD, kappa (DU_RL - DU_H) / (|DU_RL| + |DU_H|), kappa = 1.
    np.testing.assert_allclose(agent._priorities(td, b, 1e-3), [0.501 + np.exp(1.5 / 2.5), 0.201], rtol=1e-6)
    np.testing.assert_allclose(agent._priorities(td, b, 1e-3), tdrd_priority(td, b.delta, b.du_rl, b.du_h, 1e-3))
    printed = _agent("hiril", rd_scale=None)  # Eq. (28) as printed
    np.testing.assert_allclose(printed._priorities(td, b, 1e-3), [0.501 + np.exp(1.5), 0.201], rtol=1e-6)
    no_rd = _agent("hiril", risk_difference=False)
    np.testing.assert_allclose(no_rd._priorities(td, b, 1e-3), td_priority(td, 1e-3))
    for name in ("td3", "iarl", "hula"):  # baselines: Eq. (27) even on human rows
        np.testing.assert_allclose(_agent(name)._priorities(td, b, 1e-3), td_priority(td, 1e-3))


def test_hiril_rd_term_can_use_du_rescored_by_the_current_critic():
    agent, buf = _agent("hiril", rd_du="current", rd_scale=None), filled_replay()
    b = buf.sample(6, np.random.default_rng(0))
    b = b._replace(delta=np.array([True, False, True, False, False, False]),
                   du_rl=np.full(6, 50.0, np.float32), du_h=np.zeros(6, np.float32))  # stale stored values
    td = np.zeros(6)
    state = agent.gen_learn.get_state()
    k = agent._priorities(td, b, 1e-3)
    agent.gen_learn.set_state(state)
    du_rl, du_h = agent._du(b.obs[[0, 2]], b.a_rl[[0, 2]], b.a_h[[0, 2]])
    np.testing.assert_allclose(k[[0, 2]], 1e-3 + np.exp(du_rl - du_h), rtol=1e-6)
    np.testing.assert_allclose(k[[1, 3, 4, 5]], 1e-3)
    assert np.all(k < 1e-3 + np.exp(10.0))  # the stale stored DU (exp(50)) was not used


def test_terminated_rows_do_not_bootstrap_truncated_rows_do():
    for name in ("td3", "hiril"):
        agent, buf = _agent(name, target_noise=0.0), filled_replay()
        batch = buf.sample(8, np.random.default_rng(0))
        b = agent._batch_tensors(batch)
        b["reward"] = torch.full((8,), 3.0)
        b["terminated"] = torch.ones(8, dtype=torch.bool)
        b["truncated"] = torch.zeros(8, dtype=torch.bool)
        assert float(agent._critic_step(b, torch.zeros(8, ACT_DIM)).target_mean) == pytest.approx(3.0)
        b["terminated"], b["truncated"] = b["truncated"], b["terminated"]  # now all truncated
        assert float(agent._critic_step(b, torch.zeros(8, ACT_DIM)).target_mean) != pytest.approx(3.0)


def test_config_validation_says_what_to_fix():
    with pytest.raises(ValueError, match="gamma must be in"):
        HiRILConfig(gamma=1.0)
    with pytest.raises(ValueError, match="du_mode must be one of"):
        HiRILConfig(du_mode="both")
    with pytest.raises(ValueError, match="rd_du"):
        HiRILConfig(rd_du="fresh")
    with pytest.raises(ValueError, match="critic_pooling"):
        HiRILConfig(critic_pooling="sum")
    with pytest.raises(ValueError, match="bc_weight"):
        HiRILConfig(bc_weight=-1.0)
    with pytest.raises(ValueError, match="policy_delay must be a positive int"):
        HiRILConfig(policy_delay=0)
    from hiril.nets.critic import BIQNConfig
    with pytest.raises(ValueError, match="needs a Bayesian critic"):
        HiRILConfig(biqn=BIQNConfig(bayesian_layers=0))
    assert HiRILConfig(biqn=BIQNConfig(bayesian_layers=0), du_mode="aleatoric").du_mode == DUMode.ALEATORIC
    with pytest.raises(ValueError, match="unknown agent"):
        make_agent("sac", (OBS_DIM,), ACT_DIM)
    with pytest.raises(TypeError, match="needs a TD3Config"):
        make_agent("td3", (OBS_DIM,), ACT_DIM, HiRILConfig())
    assert sorted(AGENTS) == sorted(NAMES)


def test_paper_defaults():
    c = HiRILConfig()
    assert (c.batch_size, c.gamma, c.critic_lr, c.actor_lr, c.policy_delay) == (128, 0.95, 5e-4, 2e-4, 2)
    assert (c.expl_start, c.expl_end, c.biqn.k_tau, c.biqn.k_theta, c.biqn.kappa) == (1.0, 0.05, 8, 8, 1.0)
    assert c.hidden == (256, 128, 64) and c.du_mode == "dual" and c.bc and c.risk_difference
    assert HULAConfig().biqn.bayesian_layers == 0 and c.biqn.bayesian_layers >= 1
    r = ReplayConfig()
    assert (r.capacity, r.alpha, r.beta, r.eps, r.prioritized) == (38_400, 1.0, 1.0, 1e-3, True)
