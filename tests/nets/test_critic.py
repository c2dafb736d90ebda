import dataclasses

import pytest
import torch

from hiril.nets import Actor, BIQNConfig, BIQNCritic, TwinQ
from hiril.nets.bayes import BayesLinear
from hiril.nets.trunk import BEVTrunk


def _critic(obs_shape=(6,), act_dim=2, seed=0, **cfg):
    return BIQNCritic(obs_shape, act_dim, BIQNConfig(**cfg), generator=torch.Generator().manual_seed(seed))


def test_defaults_are_table_a1():
    c = BIQNConfig()
    assert (c.hidden, c.n_cos, c.k_tau, c.k_theta, c.kappa, c.conv_channels) == ((256, 128, 64), 64, 8, 8, 1.0, (6, 16))


@pytest.mark.parametrize("bayesian_layers", [0, 1, 2, 4])
@pytest.mark.parametrize("head_layers", [1, 2])
def test_kinematic_output_shape(bayesian_layers, head_layers):
    critic = _critic(bayesian_layers=bayesian_layers, head_layers=head_layers)
    g = torch.Generator().manual_seed(1)
    taus = critic.sample_taus(5, 7, g)
    z = critic(torch.randn(5, 6), torch.rand(5, 2), taus, 3, g)
    assert z.shape == (5, 3, 7)
    assert taus.shape == (5, 7) and float(taus.min()) >= 0 and float(taus.max()) < 1
    n_bayes = sum(isinstance(m, BayesLinear) for m in critic.modules())
    assert n_bayes == bayesian_layers


def test_bev_observation_uses_the_conv_trunk():
    critic = _critic(obs_shape=(4, 48, 48))
    assert isinstance(critic.encoder, BEVTrunk)
    assert [m.out_channels for m in critic.encoder.modules() if isinstance(m, torch.nn.Conv2d)] == [6, 16]
    z = critic(torch.randn(3, 4, 48, 48), torch.rand(3, 2), critic.sample_taus(3, 8), 8)
    assert z.shape == (3, 8, 8)


def test_one_weight_sample_is_shared_across_batch_and_taus():
    critic = _critic(bayesian_layers=2)
    g = torch.Generator().manual_seed(2)
    obs = torch.randn(1, 6).expand(4, 6)
    act = torch.rand(1, 2).expand(4, 2)
    taus = torch.rand(1, 5).expand(4, 5)
    z = critic(obs, act, taus, 6, g)  # identical rows -> identical outputs per theta sample
    assert torch.allclose(z, z[:1].expand_as(z), atol=1e-6)
    assert z[0].std(dim=0).min() > 0  # but different theta samples differ


def test_plain_iqn_has_no_weight_noise():
    critic = _critic(bayesian_layers=0)
    z = critic(torch.randn(2, 6), torch.rand(2, 2), torch.rand(2, 4), 5)
    assert torch.equal(z, z[:, :1].expand_as(z))
    assert critic.kl().item() == 0.0


def test_kl_is_the_sum_over_bayesian_layers():
    critic = _critic(bayesian_layers=3)
    layers = critic.bayes_layers()
    assert len(layers) == 3
    assert torch.allclose(critic.kl(), sum(layer.kl() for layer in layers))


def test_q_bar_is_the_mean_of_z_over_theta_and_tau_samples():
    critic = _critic()
    obs, act = torch.randn(4, 6), torch.rand(4, 2)
    q = critic.q_bar(obs, act, k_tau=5, k_theta=3, generator=torch.Generator().manual_seed(3))
    g = torch.Generator().manual_seed(3)
    taus = critic.sample_taus(4, 5, g)
    z = critic(obs, act, taus, 3, g)
    assert q.shape == (4,)
    assert torch.allclose(q, z.mean(dim=(1, 2)), atol=1e-6)


@pytest.mark.parametrize("bayesian_layers", [1, 2])
def test_noise_drawn_beforehand_gives_the_same_z_as_noise_drawn_inside(bayesian_layers):
    # A compiled update (AgentConfig.compile) draws taus and weight noise before the arithmetic;
    # the same generator calls in the same order must give the same Z, bit for bit.
    critic = _critic(bayesian_layers=bayesian_layers)
    obs, act = torch.randn(4, 6), torch.rand(4, 2)
    g = torch.Generator().manual_seed(11)
    inside = critic(obs, act, critic.sample_taus(4, 5, g), 3, g)
    g = torch.Generator().manual_seed(11)
    taus = critic.sample_taus(4, 5, g)
    eps = critic.draw(3, g)
    assert len(eps) == bayesian_layers
    assert torch.equal(critic(obs, act, taus, 3, eps=eps), inside)
    q = critic.q_bar(obs, act, 5, 3, noise=(taus, eps))
    assert torch.equal(q, inside.mean(dim=(1, 2)))
    with pytest.raises(ValueError, match="eps must be"):
        critic(obs, act, taus, 2, eps=eps)  # noise of 3 weight samples for 2


def test_same_seed_same_network_and_outputs():
    a, b, c = _critic(seed=5), _critic(seed=5), _critic(seed=6)
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.equal(pa, pb)
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.parameters(), c.parameters()))
    obs, act, taus = torch.randn(3, 6), torch.rand(3, 2), torch.rand(3, 8)
    za = a(obs, act, taus, 4, torch.Generator().manual_seed(7))
    zb = b(obs, act, taus, 4, torch.Generator().manual_seed(7))
    assert torch.equal(za, zb)


def test_bad_inputs_give_clear_errors():
    critic = _critic()
    with pytest.raises(ValueError, match="expected obs"):
        critic(torch.randn(3, 5), torch.rand(3, 2), torch.rand(3, 8), 4)
    with pytest.raises(ValueError, match="expected obs"):
        critic(torch.randn(3, 6), torch.rand(3, 2), torch.rand(2, 8), 4)
    with pytest.raises(ValueError, match="n_theta"):
        critic(torch.randn(3, 6), torch.rand(3, 2), torch.rand(3, 8), 0)
    with pytest.raises(ValueError, match="obs_shape"):
        BIQNCritic((2, 3), 2)
    with pytest.raises(ValueError, match="too small"):
        BIQNCritic((3, 8, 8), 2)
    with pytest.raises(ValueError, match="act_dim"):
        BIQNCritic((6,), 0)


@pytest.mark.parametrize(
    "field, value, match",
    [("hidden", (64,), "needs >= 2"), ("hidden", (64, 0), "positive"), ("k_theta", 0, "k_theta"),
     ("kappa", 0.0, "kappa"), ("bayesian_layers", 5, "bayesian_layers"), ("head_layers", 4, "head_layers"),
     ("prior_sigma", 0.0, "prior_sigma"), ("kl_weight", -1.0, "kl_weight"), ("sigma_z", -0.1, "sigma_z")],
)
def test_config_validation_says_what_to_fix(field, value, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(BIQNConfig(), **{field: value})


def test_actor_outputs_bounded_actions_for_both_observation_kinds():
    g = torch.Generator().manual_seed(0)
    actor = Actor((6,), 2, generator=g)
    a = actor(torch.randn(7, 6) * 100)
    assert a.shape == (7, 2) and float(a.detach().abs().max()) <= 1.0
    bev = Actor((4, 32, 32), 2, generator=g)
    assert bev(torch.randn(2, 4, 32, 32)).shape == (2, 2)
    assert [m.out_features for m in actor.net if isinstance(m, torch.nn.Linear)] == [256, 128, 64, 2]


def test_twin_q_has_two_independent_heads_of_the_same_widths():
    q = TwinQ((6,), 2, generator=torch.Generator().manual_seed(0))
    obs, act = torch.randn(5, 6), torch.rand(5, 2)
    q1, q2 = q(obs, act)
    assert q1.shape == q2.shape == (5,)
    assert not torch.allclose(q1, q2)
    assert torch.equal(q.q1(obs, act), q1)
    assert [m.out_features for m in q.q1_net if isinstance(m, torch.nn.Linear)] == [256, 128, 64, 1]


def _short_training(seed: int) -> list[torch.Tensor]:
    from hiril.nets import biqn_critic_loss

    g = torch.Generator().manual_seed(seed)
    critic = BIQNCritic((6,), 2, generator=g)
    target = BIQNCritic((6,), 2, generator=g)
    opt = torch.optim.Adam(critic.parameters(), lr=5e-4)
    for _ in range(10):
        obs, nxt = torch.randn(32, 6, generator=g), torch.randn(32, 6, generator=g)
        act, nact = torch.rand(32, 2, generator=g), torch.rand(32, 2, generator=g)
        out = biqn_critic_loss(critic, target, obs, act, torch.randn(32, generator=g), nxt, nact,
                               torch.zeros(32), 0.95, generator=g)
        opt.zero_grad()
        out.loss.backward()
        opt.step()
    return [p.detach().clone() for p in critic.parameters()]


def test_training_twice_with_one_seed_is_bitwise_identical():
    a, b, c = _short_training(11), _short_training(11), _short_training(12)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))


@pytest.mark.parametrize("head_layers", [1, 2])
def test_shared_tau_fast_path_equals_the_per_state_computation(head_layers):
    critic = _critic(head_layers=head_layers, bayesian_layers=2)
    taus = critic.sample_taus(5, 6, torch.Generator().manual_seed(8))
    assert taus.shape == (5, 6) and taus.stride(0) == 0  # one row shared by the batch (default)
    obs, act = torch.randn(5, 6), torch.rand(5, 2)
    fast = critic(obs, act, taus, 4, torch.Generator().manual_seed(9))
    slow = critic(obs, act, taus.contiguous(), 4, torch.Generator().manual_seed(9))
    assert torch.allclose(fast, slow, atol=1e-6)
    per_state = _critic(shared_taus=False).sample_taus(5, 6, torch.Generator().manual_seed(8))
    assert per_state.stride(0) != 0 and not torch.allclose(per_state[0], per_state[1])
