"""DU estimators (hiril/risk.py) against models with analytically known variance."""

import pytest
import torch

from hiril.nets import BIQNConfig, BIQNCritic
from hiril.nets.bayes import softplus_inverse
from hiril.risk import DUMode, du_from_samples, dual_uncertainty, return_variance

torch.set_num_threads(1)

S, K = 0.8, 2.0  # theta ~ N(0, S^2); f(theta, tau) = theta + tau + K * theta * (tau - 1/2)
TRUE_EPI = S**2  # Var_theta E_tau f = Var(theta + 1/2)
TRUE_ALE = (1 + K**2 * S**2) / 12  # E_theta Var_tau f = E[(1 + K theta)^2] / 12
TRUE_VAR = TRUE_EPI + TRUE_ALE


def plugin_variance(z: torch.Tensor, sigma_z: float = 0.0) -> torch.Tensor:
    """Eq. (19)-(20) with the 1/(M M') factor restored but NO sample correction: biased low.

    z [B, M, N] -> sigma_z + mean(z^2) - mean(z)^2 [B].
    """
    return sigma_z + z.square().mean(dim=(1, 2)) - z.mean(dim=(1, 2)).square()


def _known_model_draws(reps: int, m: int, n: int, seed: int = 0) -> torch.Tensor:
    """reps independent crossed grids z [reps, M, N] of f(theta_i, tau_j), in float64."""
    g = torch.Generator().manual_seed(seed)
    theta = S * torch.randn(reps, m, 1, generator=g, dtype=torch.float64)
    tau = torch.rand(reps, 1, n, generator=g, dtype=torch.float64)
    return theta + tau + K * theta * (tau - 0.5)


@pytest.mark.parametrize("m, n", [(8, 8), (2, 3), (5, 2)])
def test_estimators_are_unbiased_for_a_known_model(m, n):
    z = _known_model_draws(40000, m, n)
    for mode, truth in ((DUMode.DUAL, TRUE_VAR), (DUMode.EPISTEMIC, TRUE_EPI), (DUMode.ALEATORIC, TRUE_ALE)):
        du = du_from_samples(z, mode)
        se = du.std() / du.shape[0] ** 0.5
        assert abs(du.mean().item() - truth) < 4 * se.item() + 1e-9, (mode, du.mean().item(), truth)


def test_dual_is_epistemic_plus_aleatoric_law_of_total_variance():
    z = _known_model_draws(500, 8, 8, seed=1)
    dual = du_from_samples(z, DUMode.DUAL, sigma_z=0.3)
    parts = du_from_samples(z, DUMode.EPISTEMIC) + du_from_samples(z, DUMode.ALEATORIC, sigma_z=0.3)
    assert torch.allclose(dual, parts, atol=1e-12)


def test_printed_eq20_plugin_variance_is_biased_low():
    # The correction matters: the plug-in misses TRUE_EPI / M + TRUE_ALE-part / N on average.
    z = _known_model_draws(40000, 8, 8, seed=2)
    plug = plugin_variance(z)
    se = (plug.std() / plug.shape[0] ** 0.5).item()
    assert TRUE_VAR - plug.mean().item() > 8 * se
    dual = du_from_samples(z)
    assert abs(dual.mean().item() - TRUE_VAR) < 4 * (dual.std() / dual.shape[0] ** 0.5).item()


def test_sigma_z_is_added_to_dual_and_aleatoric_only():
    z = _known_model_draws(3, 4, 5, seed=3)
    for mode, added in ((DUMode.DUAL, 0.5), (DUMode.ALEATORIC, 0.5), (DUMode.EPISTEMIC, 0.0)):
        assert torch.allclose(du_from_samples(z, mode, 0.5) - du_from_samples(z, mode), torch.full((3,), added,
                                                                                                  dtype=z.dtype))


def test_aleatoric_with_one_theta_sample_is_the_variance_over_taus():
    z = torch.tensor([[[1.0, 2.0, 4.0]]])
    assert torch.allclose(du_from_samples(z, "aleatoric"), torch.tensor([torch.tensor([1.0, 2.0, 4.0]).var()]))


def test_bad_estimator_inputs_raise():
    with pytest.raises(ValueError, match="N=1"):
        du_from_samples(torch.zeros(2, 4, 1))
    with pytest.raises(ValueError, match="M=1"):
        du_from_samples(torch.zeros(2, 1, 4), DUMode.EPISTEMIC)
    with pytest.raises(ValueError, match="not one of"):
        du_from_samples(torch.zeros(2, 4, 4), "total")
    with pytest.raises(ValueError, match=r"\[B, M, N\]"):
        du_from_samples(torch.zeros(4, 4))
    with pytest.raises(ValueError, match="variance"):
        du_from_samples(torch.zeros(2, 4, 4), sigma_z=-1.0)


# A real BIQNCritic whose output is analytically known:
#   Z = w * relu(x) * (1 + cos(pi tau)) + b,  w ~ N(MU_W, SIG_W^2), b ~ N(MU_B, SIG_B^2)
# (hidden=(1, 1), n_cos=1, head_layers=1, only the output layer Bayesian; x = s + a > 0).
MU_W, SIG_W, MU_B, SIG_B = 2.0, 0.3, 0.5, 0.2


def _tiny_known_critic() -> BIQNCritic:
    cfg = BIQNConfig(hidden=(1, 1), n_cos=1, head_layers=1, bayesian_layers=1, kl_weight=0.0)
    critic = BIQNCritic((1,), 1, cfg)
    with torch.no_grad():
        for layer in critic.fc[:2]:
            layer.weight.fill_(1.0)
            layer.bias.zero_()
        critic.embedding.linear.weight.fill_(1.0)
        critic.embedding.linear.bias.fill_(1.0)
        out = critic.fc[2]
        out.weight_mu.fill_(MU_W)
        out.weight_rho.fill_(softplus_inverse(SIG_W))
        out.bias_mu.fill_(MU_B)
        out.bias_rho.fill_(softplus_inverse(SIG_B))
    return critic


def test_critic_du_matches_the_analytic_variance_of_a_known_critic():
    critic = _tiny_known_critic()
    x = torch.tensor([0.5, 1.0, 2.0])
    obs, act = (x / 2)[:, None], (x / 2)[:, None]
    g = torch.Generator().manual_seed(4)
    reps = 3000
    draws = {mode: torch.stack([dual_uncertainty(critic, obs, act, 8, 8, mode, g) for _ in range(reps)])
             for mode in DUMode}
    # E_tau(1 + cos pi tau) = 1, E_tau(1 + cos pi tau)^2 = 3/2, Var_tau = 1/2.
    epi = SIG_W**2 * x**2 + SIG_B**2
    ale = (MU_W**2 + SIG_W**2) * x**2 * 0.5
    for mode, truth in ((DUMode.EPISTEMIC, epi), (DUMode.ALEATORIC, ale), (DUMode.DUAL, epi + ale)):
        mean, se = draws[mode].mean(0), draws[mode].std(0) / reps**0.5
        assert torch.all((mean - truth).abs() < 4 * se + 1e-4), (mode, mean, truth)


def test_dual_uncertainty_is_batched_seeded_and_gradient_free():
    critic = BIQNCritic((6,), 2, generator=torch.Generator().manual_seed(0))
    obs, act = torch.randn(16, 6), torch.rand(16, 2)
    du1 = dual_uncertainty(critic, obs, act, generator=torch.Generator().manual_seed(5))
    du2 = dual_uncertainty(critic, obs, act, generator=torch.Generator().manual_seed(5))
    assert du1.shape == (16,) and not du1.requires_grad
    assert torch.equal(du1, du2)
    single = dual_uncertainty(critic, obs[:1], act[:1], generator=torch.Generator().manual_seed(5))
    assert single.shape == (1,)


def test_return_variance_of_plain_iqn_is_the_variance_over_taus():
    critic = BIQNCritic((6,), 2, BIQNConfig(bayesian_layers=0), generator=torch.Generator().manual_seed(0))
    obs, act = torch.randn(4, 6), torch.rand(4, 2)
    rv = return_variance(critic, obs, act, k_tau=16, generator=torch.Generator().manual_seed(6))
    g = torch.Generator().manual_seed(6)
    taus = critic.sample_taus(4, 16, g)
    with torch.no_grad():
        z = critic(obs, act, taus, 1, g)[:, 0]  # [B, N]
    assert torch.allclose(rv, z.var(dim=1), rtol=1e-5)


@pytest.mark.parametrize("mode", ["dual", "epistemic", "aleatoric"])
def test_numpy_fast_path_matches_the_torch_estimator(mode):
    """Small no-grad batches (the gate's case) take a NumPy path; it must give the torch numbers."""
    z = torch.randn(5, 8, 8, dtype=torch.float64) * 3 + torch.randn(5, 8, 1, dtype=torch.float64)
    fast = du_from_samples(z, mode, sigma_z=0.2)
    slow = du_from_samples(z.clone().requires_grad_(True), mode, sigma_z=0.2).detach()  # grad: torch path
    torch.testing.assert_close(fast, slow, rtol=1e-12, atol=1e-12)
    assert fast.dtype == z.dtype
