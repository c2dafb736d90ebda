import math

import pytest
import torch
from torch.distributions import Normal, kl_divergence

from hiril.nets.bayes import BayesLinear, bayes_linear, gaussian_kl, softplus_inverse


def test_softplus_inverse_roundtrip_and_rejects_non_positive():
    for x in (1e-4, 0.05, 1.0, 7.0):
        assert math.isclose(torch.nn.functional.softplus(torch.tensor(softplus_inverse(x))).item(), x, rel_tol=1e-5)
    with pytest.raises(ValueError, match="x > 0"):
        softplus_inverse(0.0)


def test_samples_follow_the_posterior_mean_and_std():
    g = torch.Generator().manual_seed(0)
    layer = BayesLinear(3, 2, prior_sigma=0.1, init_sigma=0.2)
    w, b = layer.sample(20000, g)
    assert w.shape == (20000, 2, 3) and b.shape == (20000, 2)
    assert torch.allclose(w.mean(0), layer.weight_mu, atol=0.01)
    assert torch.allclose(w.std(0), torch.full((2, 3), 0.2), atol=0.01)
    assert torch.allclose(b.std(0), torch.full((2,), 0.2), atol=0.01)


def test_reparameterised_sample_carries_gradients_to_mu_and_rho():
    layer = BayesLinear(3, 2)
    y = layer(torch.ones(4, 3), 5, torch.Generator().manual_seed(1))
    y.square().sum().backward()
    for p in (layer.weight_mu, layer.weight_rho, layer.bias_mu, layer.bias_rho):
        assert p.grad is not None and p.grad.abs().sum() > 0


def test_shared_input_matmul_equals_a_loop_over_samples():
    g = torch.Generator().manual_seed(2)
    w = torch.randn(4, 5, 3, generator=g)
    b = torch.randn(4, 5, generator=g)
    x = torch.randn(2, 6, 3, generator=g)
    y = bayes_linear(x, w, b, x_has_samples=False)
    assert y.shape == (4, 2, 6, 5)
    for m in range(4):
        assert torch.allclose(y[m], x @ w[m].T + b[m], atol=1e-6)


def test_per_sample_input_bmm_equals_a_loop_over_samples():
    g = torch.Generator().manual_seed(3)
    w = torch.randn(4, 5, 3, generator=g)
    b = torch.randn(4, 5, generator=g)
    x = torch.randn(4, 2, 6, 3, generator=g)
    y = bayes_linear(x, w, b, x_has_samples=True)
    assert y.shape == (4, 2, 6, 5)
    for m in range(4):
        assert torch.allclose(y[m], x[m] @ w[m].T + b[m], atol=1e-6)
    with pytest.raises(ValueError, match="samples"):
        bayes_linear(x[:3], w, b, x_has_samples=True)


def test_kl_matches_torch_distributions_and_vanishes_at_the_prior():
    layer = BayesLinear(3, 2, prior_sigma=0.3, init_sigma=0.1)
    with torch.no_grad():
        layer.weight_mu.normal_(generator=torch.Generator().manual_seed(4))
    ws, bs = layer.sigmas()
    prior = Normal(0.0, 0.3)
    expected = kl_divergence(Normal(layer.weight_mu, ws), prior).sum() + kl_divergence(
        Normal(layer.bias_mu, bs), prior
    ).sum()
    assert torch.allclose(layer.kl(), expected, rtol=1e-5)
    mu = torch.zeros(7)
    assert gaussian_kl(mu, torch.full((7,), 0.3), 0.3).abs().item() < 1e-6


def test_same_generator_seed_gives_same_draws():
    layer = BayesLinear(3, 2)
    x = torch.randn(5, 3)
    y1 = layer(x, 4, torch.Generator().manual_seed(9))
    y2 = layer(x, 4, torch.Generator().manual_seed(9))
    y3 = layer(x, 4, torch.Generator().manual_seed(10))
    assert torch.equal(y1, y2) and not torch.equal(y1, y3)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"in_features": 0, "out_features": 2}, "sizes"), ({"in_features": 2, "out_features": 2, "prior_sigma": 0.0},
                                                        "prior_sigma"),
     ({"in_features": 2, "out_features": 2, "init_sigma": -1.0}, "init_sigma")],
)
def test_bad_layer_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BayesLinear(**kwargs)


def test_zero_samples_rejected():
    with pytest.raises(ValueError, match="n_samples"):
        BayesLinear(2, 2)(torch.ones(1, 2), 0)
