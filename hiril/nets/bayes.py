"""Bayesian linear layer: factorised Gaussian variational posterior over weights (paper §3.3, §4.1).

q(theta) = N(mu, diag(sigma^2)), sigma = softplus(rho); a weight sample is the
reparameterisation theta_m = mu + sigma * eps_m, eps_m ~ N(0, I) (Eq. 11). The prior is
p(theta) = N(0, prior_sigma^2 I). One weight sample is shared by every row that goes
through the layer (all states of the batch and all taus) -- that sharing is what makes
the "variance over theta of the tau-mean" in hiril/risk.py an epistemic quantity, so
local reparameterisation (independent noise per row) is deliberately NOT used here.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["BayesLinear", "bayes_linear", "gaussian_kl", "softplus_inverse"]


def softplus_inverse(x: float) -> float:
    """rho with softplus(rho) = x (x > 0)."""
    if x <= 0:
        raise ValueError(f"softplus_inverse needs x > 0, got {x}")
    return x + math.log(-math.expm1(-x))


def gaussian_kl(mu: Tensor, sigma: Tensor, prior_sigma: float) -> Tensor:
    """KL( N(mu, sigma^2) || N(0, prior_sigma^2) ), summed over all elements (scalar)."""
    var_ratio = (sigma / prior_sigma) ** 2
    return 0.5 * (var_ratio + (mu / prior_sigma) ** 2 - 1.0 - torch.log(var_ratio)).sum()


def bayes_linear(x: Tensor, weight: Tensor, bias: Tensor, x_has_samples: bool) -> Tensor:
    """Apply M sampled linear maps.

    weight [M, out, in], bias [M, out].
    x_has_samples=False: x [..., in] (same input for every sample) -> [M, ..., out],
        done as ONE matmul against the stacked weights [in, M*out].
    x_has_samples=True:  x [M, ..., in] (one input per sample)     -> [M, ..., out], a bmm.
    """
    m, out, d_in = weight.shape
    if not x_has_samples:
        lead = x.shape[:-1]
        y = F.linear(x.reshape(-1, d_in), weight.reshape(m * out, d_in), bias.reshape(m * out))  # [R, M*out]
        y = y.view(-1, m, out).transpose(0, 1)  # [M, R, out]
        return y.reshape(m, *lead, out)
    if x.shape[0] != m:
        raise ValueError(f"x has {x.shape[0]} samples on dim 0 but the weights have {m}")
    lead = x.shape[1:-1]
    y = torch.baddbmm(bias.unsqueeze(1), x.reshape(m, -1, d_in), weight.transpose(1, 2))  # [M, R, out]
    return y.reshape(m, *lead, out)


class BayesLinear(nn.Module):
    """Linear layer with a Gaussian posterior over weight and bias.

    forward(x, n_samples, generator, x_has_samples, eps) -> [n_samples, ..., out] (``eps``: the
    noise of :meth:`draw`, else drawn from ``generator``).
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        prior_sigma: float = 0.1,
        init_sigma: float = 0.05,
    ) -> None:
        super().__init__()
        if in_features < 1 or out_features < 1:
            raise ValueError(f"BayesLinear sizes must be >= 1, got {in_features} -> {out_features}")
        if prior_sigma <= 0 or init_sigma <= 0:
            raise ValueError(
                f"prior_sigma ({prior_sigma}) and init_sigma ({init_sigma}) must be > 0; "
                "use a deterministic nn.Linear for a zero-variance layer"
            )
        self.in_features = in_features
        self.out_features = out_features
        self.prior_sigma = float(prior_sigma)
        self.init_sigma = float(init_sigma)
        self.weight_mu = nn.Parameter(torch.empty(out_features, in_features))
        self.weight_rho = nn.Parameter(torch.empty(out_features, in_features))
        self.bias_mu = nn.Parameter(torch.empty(out_features))
        self.bias_rho = nn.Parameter(torch.empty(out_features))
        self.reset_parameters()

    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """mu like nn.Linear (Kaiming-uniform), sigma = init_sigma everywhere."""
        nn.init.kaiming_uniform_(self.weight_mu, a=math.sqrt(5), generator=generator)
        bound = 1.0 / math.sqrt(self.in_features)
        nn.init.uniform_(self.bias_mu, -bound, bound, generator=generator)
        rho = softplus_inverse(self.init_sigma)
        nn.init.constant_(self.weight_rho, rho)
        nn.init.constant_(self.bias_rho, rho)

    def sigmas(self) -> tuple[Tensor, Tensor]:
        """Posterior std of (weight [out, in], bias [out])."""
        return F.softplus(self.weight_rho), F.softplus(self.bias_rho)

    def draw(self, n_samples: int, generator: torch.Generator | None = None) -> Tensor:
        """The standard-normal noise of n_samples weight draws, eps [M, out, in + 1] (weight and bias
        noise in one randn call): what :meth:`sample` takes from ``generator``. Drawn apart from the
        arithmetic so that a compiled update (``AgentConfig.compile``) gets it as an input."""
        mu = self.weight_mu
        return torch.randn(n_samples, self.out_features, self.in_features + 1,
                           generator=generator, device=mu.device, dtype=mu.dtype)

    def sample(self, n_samples: int, generator: torch.Generator | None = None,
               eps: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """n_samples weight draws theta_m = mu + sigma * eps_m (Eq. 11): ([M, out, in], [M, out]);
        ``eps`` [M, out, in + 1] from :meth:`draw`, or drawn here from ``generator``."""
        w_sigma, b_sigma = self.sigmas()
        mu = self.weight_mu
        if eps is None:
            eps = self.draw(n_samples, generator)  # [M, out, in + 1]
        elif eps.shape != (n_samples, self.out_features, self.in_features + 1):
            raise ValueError(f"eps must be [{n_samples}, {self.out_features}, {self.in_features + 1}], "
                             f"got {tuple(eps.shape)}")
        weight = torch.addcmul(mu, w_sigma, eps[..., :-1])  # [M, out, in]
        bias = torch.addcmul(self.bias_mu, b_sigma, eps[..., -1])  # [M, out]
        return weight, bias

    def forward(
        self,
        x: Tensor,
        n_samples: int,
        generator: torch.Generator | None = None,
        x_has_samples: bool = False,
        eps: Tensor | None = None,
    ) -> Tensor:
        if n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples}")
        weight, bias = self.sample(n_samples, generator, eps)
        return bayes_linear(x, weight, bias, x_has_samples)

    def kl(self) -> Tensor:
        """KL(q || p) of this layer's weight and bias (scalar)."""
        w_sigma, b_sigma = self.sigmas()
        return gaussian_kl(self.weight_mu, w_sigma, self.prior_sigma) + gaussian_kl(
            self.bias_mu, b_sigma, self.prior_sigma
        )

    def extra_repr(self) -> str:
        return f"{self.in_features} -> {self.out_features}, prior_sigma={self.prior_sigma}"
