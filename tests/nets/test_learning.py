"""Learning tests on one-step tasks (gamma = 0, so the TD target is the reward itself).

Aleatoric: the return is a known mixture; epistemic: training covers a narrow input slice.
"""

import math

import pytest
import torch

from hiril.nets import BIQNConfig, BIQNCritic, quantile_huber_loss
from hiril.risk import DUMode, dual_uncertainty

OBS_DIM = 4


def _slice_inputs(n: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """The narrow training slice: x ~ U(-0.25, 0.25)^4, a ~ U(-1, 1)."""
    return (torch.rand(n, OBS_DIM, generator=g) - 0.5) * 0.5, torch.rand(n, 1, generator=g) * 2 - 1


def _mixture(n: int, g: torch.Generator, spread: float = 1.0, noise: float = 0.2) -> torch.Tensor:
    sign = torch.where(torch.rand(n, generator=g) < 0.5, -spread, spread)
    return sign + noise * torch.randn(n, generator=g)


def _train(critic: BIQNCritic, reward_fn, steps: int, g: torch.Generator, batch: int = 128,
           opt: torch.optim.Optimizer | None = None) -> torch.optim.Optimizer:
    cfg = critic.config
    opt = opt or torch.optim.Adam(critic.parameters(), lr=5e-4)  # Table A1 value-network lr
    for _ in range(steps):
        x, a = _slice_inputs(batch, g)
        r = reward_fn(x, a, g)
        taus = critic.sample_taus(batch, cfg.k_tau, g)
        z = critic(x, a, taus, cfg.k_theta, g)  # [B, M, N]
        loss, _ = quantile_huber_loss(z, r[:, None, None].expand(batch, cfg.k_theta, 1), taus, cfg.kappa)
        loss = loss + cfg.kl_weight * critic.kl()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return opt


def _mixture_quantile(tau: float, spread: float, noise: float) -> float:
    """Inverse CDF of 0.5 N(-spread, noise^2) + 0.5 N(spread, noise^2), by bisection."""
    normal = torch.distributions.Normal(0.0, 1.0)

    def cdf(q: float) -> float:
        return 0.5 * float(normal.cdf(torch.tensor((q + spread) / noise))
                           + normal.cdf(torch.tensor((q - spread) / noise)))

    lo, hi = -spread - 10 * noise, spread + 10 * noise
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < tau else (lo, mid)
    return 0.5 * (lo + hi)


def test_mixture_quantiles_and_aleatoric_variance_are_learned():
    # kappa = 0.1, not Table A1's 1.0: with kappa >= the return spread the Huber quantile loss
    # is mostly quadratic and learns expectile-like values (docs/biqn.md measures this).
    torch.manual_seed(0)  # nothing random should come from here; generator below drives everything
    g = torch.Generator().manual_seed(0)
    critic = BIQNCritic((OBS_DIM,), 1, BIQNConfig(kappa=0.1), generator=g)
    opt = _train(critic, lambda x, a, gg: _mixture(x.shape[0], gg), 1200, g)
    for group in opt.param_groups:  # a lower learning rate at the end to read off the fit, not SGD noise
        group["lr"] = 1e-4
    _train(critic, lambda x, a, gg: _mixture(x.shape[0], gg), 400, g, opt=opt)
    x, a = _slice_inputs(64, g)
    check_taus = (0.1, 0.25, 0.75, 0.9)
    with torch.no_grad():
        z = critic(x, a, torch.tensor([check_taus]).expand(64, 4), 8, g)  # [64, 8, 4]
    learned = z.mean(dim=(0, 1))
    truth = torch.tensor([_mixture_quantile(t, 1.0, 0.2) for t in check_taus])  # -1.17, -1.0, 1.0, 1.17
    errors = (learned - truth).abs()
    # Measured over seeds 0-2 (docs/biqn.md): mean error 0.06-0.15, worst single tail error 0.3.
    assert errors.mean() < 0.15 and errors.max() < 0.3, (learned, truth)
    assert learned[1] < -0.7 and learned[2] > 0.7  # bimodal: a Huber-expectile fit (kappa = 1) gives +/-0.68
    true_var = 1.0 + 0.2**2
    aleatoric = dual_uncertainty(critic, x, a, k_theta=8, k_tau=64, mode=DUMode.ALEATORIC, generator=g).mean()
    assert abs(aleatoric.item() - true_var) / true_var < 0.2, aleatoric.item()


def _epistemic_in_out(critic: BIQNCritic, g: torch.Generator) -> tuple[float, float]:
    x, a = _slice_inputs(256, g)
    far_x, far_a = torch.full((256, OBS_DIM), 3.0), torch.zeros(256, 1)
    ep_in = dual_uncertainty(critic, x, a, 8, 8, DUMode.EPISTEMIC, g).mean().item()
    ep_out = dual_uncertainty(critic, far_x, far_a, 8, 8, DUMode.EPISTEMIC, g).mean().item()
    return ep_in, ep_out


def _linear_reward(x: torch.Tensor, a: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    return x.sum(-1) + a[:, 0] + _mixture(x.shape[0], g, 0.5, 0.1)


def _mean_sigma(critic: BIQNCritic) -> float:
    sig = [torch.cat([s.flatten() for s in layer.sigmas()]) for layer in critic.bayes_layers()]
    return torch.cat(sig).mean().item()


@pytest.mark.slow
def test_epistemic_is_higher_off_the_training_slice():
    g = torch.Generator().manual_seed(1)
    critic = BIQNCritic((OBS_DIM,), 1, BIQNConfig(), generator=g)  # default kl_weight (1 / 38,400, the ELBO's)
    opt = _train(critic, _linear_reward, 400, g)
    ep_in, ep_out = _epistemic_in_out(critic, g)
    assert ep_out >= 3 * ep_in, (ep_in, ep_out)
    _train(critic, _linear_reward, 1200, g, opt=opt)  # 4x the training on the same data
    ep_in2, ep_out2 = _epistemic_in_out(critic, g)
    assert ep_out2 >= 3 * ep_in2, (ep_in2, ep_out2)


@pytest.mark.slow
def test_a_strong_kl_keeps_the_off_slice_epistemic_from_decaying():
    """kl_weight 1e-2 (the former default, docs/biqn.md): the posterior stays near the prior, so
    more training on the same slice does not shrink the off-slice epistemic term."""
    g = torch.Generator().manual_seed(1)
    critic = BIQNCritic((OBS_DIM,), 1, BIQNConfig(kl_weight=1e-2), generator=g)
    opt = _train(critic, _linear_reward, 400, g)
    ep_in, ep_out = _epistemic_in_out(critic, g)
    _train(critic, _linear_reward, 1200, g, opt=opt)
    ep_in2, ep_out2 = _epistemic_in_out(critic, g)
    assert ep_out2 >= 3 * ep_in2, (ep_in2, ep_out2)
    assert ep_out2 >= 0.7 * ep_out, (ep_out, ep_out2)
    assert _mean_sigma(critic) >= 0.9 * critic.config.init_sigma


@pytest.mark.slow
def test_without_kl_the_posterior_std_shrinks():
    g = torch.Generator().manual_seed(1)
    critic = BIQNCritic((OBS_DIM,), 1, BIQNConfig(kl_weight=0.0), generator=g)
    _train(critic, _linear_reward, 1600, g)
    assert _mean_sigma(critic) < 0.9 * critic.config.init_sigma
    assert math.isfinite(_mean_sigma(critic))
