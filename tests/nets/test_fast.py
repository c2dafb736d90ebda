"""The NumPy mirror (hiril.nets.fast) computes what the torch nets compute, and agents use it
only where it applies."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hiril.agents import make_agent
from hiril.nets.actor import Actor
from hiril.nets.bayes import BayesLinear, bayes_linear
from hiril.nets.critic import BIQNConfig, BIQNCritic
from hiril.nets.fast import MAX_ROWS, FastPolicy, supports
from hiril.risk import DUMode, du_from_samples
from hiril.train.loop import TrainConfig


def torch_z(critic: BIQNCritic, obs: np.ndarray, act: np.ndarray, taus: np.ndarray, draws) -> np.ndarray:
    """BIQNCritic.forward with the given taus and weight draws (instead of its own sampling)."""
    b = obs.shape[0]
    with torch.no_grad():
        phi = critic.embedding(torch.as_tensor(taus)[None])  # [1, N, d]
        h = torch.cat([torch.as_tensor(obs), torch.as_tensor(act)], dim=-1)
        has_m = False
        for i, layer in enumerate(critic.fc):
            if i == critic.merge_index:
                h = h.unsqueeze(-2) * phi
            if isinstance(layer, BayesLinear):
                w, bias = (torch.as_tensor(x) for x in draws[i])
                h = bayes_linear(h, w, bias, x_has_samples=has_m)
                has_m = True
            else:
                h = layer(h)
            if i < len(critic.fc) - 1:
                h = torch.relu(h)
        return h.squeeze(-1).transpose(0, 1).numpy().reshape(b, len(draws[-1][0]), len(taus))


@pytest.mark.parametrize("layout", [dict(), dict(head_layers=2), dict(bayesian_layers=2), dict(bayesian_layers=4)])
def test_numpy_critic_matches_torch_for_the_same_taus_and_weight_draws(layout: dict) -> None:
    gen = torch.Generator().manual_seed(3)
    critic = BIQNCritic((20,), 2, BIQNConfig(hidden=(32, 16, 8), n_cos=16, **layout), generator=gen)
    with torch.no_grad():  # posterior stds unlike the init value, so a wrong softplus would show
        for layer in critic.fc:
            if isinstance(layer, BayesLinear):
                layer.weight_rho.uniform_(-4.0, 0.0, generator=gen)
    actor = Actor((20,), 2, (32, 16, 8), generator=gen)
    fast = FastPolicy(actor, critic)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((5, 20)).astype(np.float32)
    act = rng.uniform(-1, 1, (5, 2)).astype(np.float32)
    taus = rng.random(7, dtype=np.float32)
    draws = fast.bayes_samples(6, rng)
    z = fast.critic_z(obs, act, taus, draws)
    assert z.shape == (5, 6, 7)
    np.testing.assert_allclose(z, torch_z(critic, obs, act, taus, draws), rtol=1e-5, atol=1e-6)
    with torch.no_grad():
        np.testing.assert_allclose(fast.actor(obs), actor(torch.as_tensor(obs)).numpy(), rtol=1e-5, atol=1e-6)


def test_weight_draws_follow_the_posterior() -> None:
    critic = BIQNCritic((6,), 2, BIQNConfig(hidden=(8, 4), n_cos=4, init_sigma=0.3))
    fast = FastPolicy(Actor((6,), 2, (8, 4)), critic)
    w, b = fast.bayes_samples(20_000, np.random.default_rng(1))[-1]
    layer = critic.fc[-1]
    np.testing.assert_allclose(w.mean(0), layer.weight_mu.detach().numpy(), atol=0.02)
    np.testing.assert_allclose(w.std(0), 0.3, atol=0.01)  # softplus(rho) = init_sigma
    np.testing.assert_allclose(b.std(0), 0.3, atol=0.01)


def test_the_mirror_sees_optimizer_steps_and_loaded_weights_without_a_copy() -> None:
    agent = make_agent("hiril", (12,), 2, TrainConfig().agent_config())
    obs = np.random.default_rng(0).standard_normal((2, 12)).astype(np.float32)
    fast = agent.fast_policy(2)
    assert fast is not None and fast.has_critic
    with torch.no_grad():
        for p in agent.actor.parameters():
            p.add_(0.1)  # in place, as Adam does
        ref = agent.actor(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(agent.act(obs, explore=False), ref, rtol=1e-5, atol=1e-6)
    agent.actor.net[0].weight = torch.nn.Parameter(agent.actor.net[0].weight.detach().clone())  # replaced
    assert not fast.valid()
    assert agent.fast_policy(2) is not fast  # rebuilt on the new tensor


def test_agent_du_on_the_numpy_path_has_the_torch_path_distribution() -> None:
    """Same critic, many DU estimates of one (s, a) from each path: equal means and spreads."""
    agent = make_agent("hiril", (12,), 2, TrainConfig().agent_config())
    with torch.no_grad():
        agent.critic.fc[-1].weight_rho.fill_(-1.5)  # a posterior wide enough for a visible DU
    obs = np.random.default_rng(0).standard_normal((1, 12)).astype(np.float32)
    act = np.array([[0.3, -0.2]], dtype=np.float32)
    fast_du = np.array([agent.risk(obs, act)[0] for _ in range(3000)])
    with torch.no_grad():
        o, a = torch.as_tensor(obs).expand(3000, 12), torch.as_tensor(act).expand(3000, 2)
        z = torch.stack([agent.critic(o[:1], a[:1], agent.critic.sample_taus(1, 8), 8) for _ in range(3000)])
        torch_du = du_from_samples(z[:, 0], DUMode.DUAL, 0.0).numpy()
    se = np.sqrt(fast_du.var() / 3000 + torch_du.var() / 3000)
    assert abs(fast_du.mean() - torch_du.mean()) < 4 * se
    assert 0.85 < fast_du.std() / torch_du.std() < 1.15


def test_agents_use_the_mirror_only_where_it_applies() -> None:
    cfg = TrainConfig().agent_config()
    agent = make_agent("hiril", (12,), 2, cfg)
    assert agent.fast_policy(MAX_ROWS) is not None
    assert agent.fast_policy(MAX_ROWS + 1) is None  # large batches: torch
    off = make_agent("hiril", (12,), 2, type(cfg)(**{**cfg.__dict__, "fast_inference": False}))
    assert off.fast_policy(1) is None
    td3 = make_agent("td3", (12,), 2, TrainConfig(algo="td3").agent_config())
    assert td3.fast_policy(1) is not None and not td3.fast_policy(1).has_critic  # actor only
    bev = make_agent("hiril", (4, 32, 32), 2, cfg)
    assert bev.fast_policy(1) is None and not supports(bev.actor, bev.critic)  # conv trunk: torch
    obs = np.random.default_rng(0).standard_normal((3, 12)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_allclose(agent.act(obs, explore=False), agent.actor(torch.as_tensor(obs)).numpy(),
                                   rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match=r"obs must be \[B, 12\]"):
        agent.act(obs[:, :5], explore=False)
    with pytest.raises(ValueError, match=r"act must be \[3, 2\]"):
        agent.risk(obs, np.zeros((3, 3), np.float32))
