"""BIQN critic Z_{theta,tau}(s, a) for continuous actions (paper §4.1, Eq. 12, 14).

Layout (Table A1 widths, hidden = (256, 128, 64); defaults head_layers = 1, bayesian_layers = 1):

    x = [encoder(obs), act]                       [B, D + A]      (BEV: conv (6,16) encoder)
    psi = FC256-ReLU-FC128-ReLU-FC64-ReLU (x)     [B, 64]         deterministic trunk
    phi = ReLU(Linear(cos(pi i tau)))             [1 or B, N, 64] IQN cosine embedding
    h = psi * phi                                 [B, N, 64]      IQN merge (Hadamard)
    Z = BayesFC1 (h), theta_1..theta_M            [M, B, N]       Bayesian output layer

head_layers = 2 moves the merge one layer earlier (Dopamine's IQN: merge at 128, then FC64).
`bayesian_layers` of the FC layers, counted from the output, are BayesLinear; every
weight sample theta_m (m = 1..n_theta) is shared by the whole batch and all taus, so the
output is Z [B, n_theta, N]. Both layout choices are measured in docs/biqn.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from hiril.nets.bayes import BayesLinear
from hiril.nets.embedding import CosineEmbedding
from hiril.nets.trunk import check_hidden, init_module_, make_obs_encoder

__all__ = ["BIQNConfig", "BIQNCritic"]


@dataclass(frozen=True)
class BIQNConfig:
    """BIQN critic hyper-parameters; defaults are the paper's Table A1 plus measured choices."""

    hidden: tuple[int, ...] = (256, 128, 64)
    """FC widths (Table A1: 256, 128, 64)."""
    n_cos: int = 64
    """Number of cosines in the IQN tau embedding."""
    k_tau: int = 8
    """Default number of tau samples for Q-bar (Eq. 14) and DU (Eq. 19-20); Table A1 k_tau."""
    k_theta: int = 8
    """Default number of weight samples theta_m (M in Eq. 15, K_theta in Eq. 14); Table A1 k_theta."""
    kappa: float = 1.0
    """Huber threshold of the quantile Huber loss (Table A1)."""
    head_layers: int = 1
    """FC layers after the IQN merge psi(s,a) * phi(tau): 1 = merge right before the output layer
    (default, measured cheapest), 2 = Dopamine-style IQN (FC hidden[-1] after the merge)."""
    shared_taus: bool = True
    """sample_taus draws ONE set of N taus for the whole batch, returned as a stride-0 expanded
    [B, N] view; forward sees the stride and embeds the N taus once instead of B*N times.
    Per-state estimates stay unbiased (docs/biqn.md measures the speed-up)."""
    bayesian_layers: int = 1
    """How many FC layers, counted from the output, are Bayesian (1 = Bayesian output layer on a
    deterministic trunk, len(hidden)+1 = all FC layers). 0 = plain IQN (no epistemic term)."""
    prior_sigma: float = 0.1
    """Std of the zero-mean Gaussian weight prior p(theta)."""
    init_sigma: float = 0.05
    """Initial posterior std of every Bayesian weight."""
    kl_weight: float = 1 / 38_400
    """Multiplier of KL(q||p) (summed over Bayesian params) added to the batch-mean BIQN loss.
    Eq. (5)/(10): the ELBO sums the log-likelihood over the data and subtracts the KL once, so a
    per-transition (batch-mean) loss carries KL / N; N = 38,400, the replay capacity of Table A1
    (Blundell et al. 2015 weigh minibatches the same way). Eq. (11) drops the KL term. The
    earlier default 1e-2 (384x more), chosen on a one-step toy task, pulled the output layer's
    weight means to 0 and its std to the prior on the driving task, after which the last hidden
    layer's ReLUs died within ~4,000 steps and Z(s, a) was the same for every state (docs/biqn.md)."""
    conv_channels: tuple[int, ...] = (6, 16)
    """Channels of the BEV conv trunk (Table A1), used when obs_shape is (C, H, W)."""
    sigma_z: float = 0.0
    """Output-noise variance sigma_z of Eq. (18), added to the DU estimate."""

    def __post_init__(self) -> None:
        hidden = check_hidden(self.hidden, "BIQNConfig.hidden")
        if len(hidden) < 2:
            raise ValueError(
                f"BIQNConfig.hidden={self.hidden!r} needs >= 2 widths (trunk, then the tau merge), "
                "e.g. (256, 128, 64)"
            )
        for name in ("n_cos", "k_tau", "k_theta"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"BIQNConfig.{name}={v!r} must be a positive int")
        if self.kappa <= 0:
            raise ValueError(f"BIQNConfig.kappa={self.kappa} must be > 0 (Table A1 uses 1.0)")
        n_fc = len(hidden) + 1
        if not isinstance(self.head_layers, int) or not 1 <= self.head_layers <= len(hidden):
            raise ValueError(
                f"BIQNConfig.head_layers={self.head_layers!r} must be an int in [1, {len(hidden)}] "
                "(FC layers after the tau merge; the trunk keeps at least one FC layer)"
            )
        if not isinstance(self.bayesian_layers, int) or not 0 <= self.bayesian_layers <= n_fc:
            raise ValueError(
                f"BIQNConfig.bayesian_layers={self.bayesian_layers!r} must be an int in [0, {n_fc}] "
                f"(number of FC layers, from the output, that are Bayesian)"
            )
        if self.prior_sigma <= 0 or self.init_sigma <= 0:
            raise ValueError(
                f"BIQNConfig.prior_sigma={self.prior_sigma} and init_sigma={self.init_sigma} must be > 0"
            )
        if self.kl_weight < 0:
            raise ValueError(f"BIQNConfig.kl_weight={self.kl_weight} must be >= 0")
        if self.sigma_z < 0:
            raise ValueError(f"BIQNConfig.sigma_z={self.sigma_z} is a variance and must be >= 0")
        check_hidden(self.conv_channels, "BIQNConfig.conv_channels")


class BIQNCritic(nn.Module):
    """Z_{theta,tau}(s, a), Eq. (12). See the module docstring for the layout."""

    def __init__(
        self,
        obs_shape: tuple[int, ...],
        act_dim: int,
        config: BIQNConfig = BIQNConfig(),
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(act_dim, int) or act_dim < 1:
            raise ValueError(f"act_dim={act_dim!r} must be a positive int")
        self.config = config
        self.obs_shape = tuple(int(s) for s in obs_shape)
        self.act_dim = act_dim
        self.encoder, feat_dim = make_obs_encoder(self.obs_shape, config.conv_channels)
        dims = [feat_dim + act_dim, *config.hidden, 1]
        n_fc = len(dims) - 1
        self.merge_index = n_fc - config.head_layers  # tau embedding multiplies this FC layer's input
        first_bayes = n_fc - config.bayesian_layers
        self.fc = nn.ModuleList(
            BayesLinear(dims[i], dims[i + 1], config.prior_sigma, config.init_sigma)
            if i >= first_bayes
            else nn.Linear(dims[i], dims[i + 1])
            for i in range(n_fc)
        )
        self.embedding = CosineEmbedding(config.n_cos, dims[self.merge_index])
        self.relu: Callable[[Tensor], Tensor] = torch.relu
        """The FC layers' activation (swapped by hiril.nets.trunk.save_relu_outputs for a compiled update)."""
        init_module_(self, generator)
        for layer in self.fc:
            if isinstance(layer, BayesLinear):
                layer.reset_parameters(generator)

    def sample_taus(self, batch: int, n: int, generator: torch.Generator | None = None) -> Tensor:
        """taus [batch, n] ~ U(0, 1), on the critic's device (one shared row if config.shared_taus)."""
        p = self.embedding.linear.weight
        if self.config.shared_taus:
            return torch.rand(1, n, generator=generator, device=p.device, dtype=p.dtype).expand(batch, n)
        return torch.rand(batch, n, generator=generator, device=p.device, dtype=p.dtype)

    def forward(
        self,
        obs: Tensor,
        act: Tensor,
        taus: Tensor,
        n_theta: int,
        generator: torch.Generator | None = None,
        eps: list[Tensor] | None = None,
    ) -> Tensor:
        """obs [B, *obs_shape], act [B, A], taus [B, N] in [0, 1) -> Z [B, n_theta, N].

        One independent weight sample theta_m per m, shared across the batch and taus; its noise
        is ``eps`` (from :meth:`draw`) or drawn from ``generator``.
        taus may be a stride-0 expanded view (same taus for every state); it is then embedded once.
        """
        b = obs.shape[0]
        if tuple(obs.shape[1:]) != self.obs_shape or act.shape != (b, self.act_dim) or taus.dim() != 2 \
                or taus.shape[0] != b:
            raise ValueError(
                f"expected obs [B, {', '.join(map(str, self.obs_shape))}], act [B, {self.act_dim}], "
                f"taus [B, N]; got obs {tuple(obs.shape)}, act {tuple(act.shape)}, taus {tuple(taus.shape)}"
            )
        if n_theta < 1:
            raise ValueError(f"n_theta must be >= 1, got {n_theta}")
        # Taus shared by the batch (a stride-0 view from sample_taus): embed one row, broadcast.
        shared = b > 1 and taus.stride(0) == 0
        phi = self.embedding(taus[:1] if shared else taus)  # [1 or B, N, d]
        h = torch.cat([self.encoder(obs), act], dim=-1)  # [B, D + A]
        has_m = False  # becomes True once a Bayesian layer adds the leading sample axis
        last = len(self.fc) - 1
        j = 0  # Bayesian layers met so far (the index into eps)
        for i, layer in enumerate(self.fc):
            if i == self.merge_index:
                h = h.unsqueeze(-2) * phi  # ([M,] B, 1, d) * (1 or B, N, d) -> ([M,] B, N, d)
            if isinstance(layer, BayesLinear):
                h = layer(h, n_theta, generator, has_m, None if eps is None else eps[j])  # [M, B, (N,) d_out]
                has_m = True
                j += 1
            else:
                h = layer(h)
            if i < last:
                h = self.relu(h)
        z = h.squeeze(-1)  # [M, B, N] or [B, N]
        if not has_m:  # bayesian_layers = 0: plain IQN, identical for every theta
            return z.unsqueeze(1).expand(b, n_theta, z.shape[-1])
        return z.transpose(0, 1)  # [B, M, N]

    def draw(self, n_theta: int, generator: torch.Generator | None = None) -> list[Tensor]:
        """The weight noise of one forward pass with n_theta samples: BayesLinear.draw of each
        Bayesian layer, input side first, which is the order forward draws them in."""
        return [layer.draw(n_theta, generator) for layer in self.bayes_layers()]

    def q_bar(
        self,
        obs: Tensor,
        act: Tensor,
        k_tau: int | None = None,
        k_theta: int | None = None,
        generator: torch.Generator | None = None,
        noise: tuple[Tensor, list[Tensor]] | None = None,
    ) -> Tensor:
        """Q-bar(s, a), Eq. (14): mean of Z over K_theta weight and K_tau quantile samples -> [B].
        ``noise`` = (taus [B, K_tau], eps) drawn beforehand (sample_taus, then draw), else drawn here."""
        k_tau = self.config.k_tau if k_tau is None else k_tau
        k_theta = self.config.k_theta if k_theta is None else k_theta
        if noise is None:
            taus = self.sample_taus(obs.shape[0], k_tau, generator)
            return self(obs, act, taus, k_theta, generator).mean(dim=(1, 2))  # [B]
        taus, eps = noise
        return self(obs, act, taus, k_theta, eps=eps).mean(dim=(1, 2))  # [B]

    def kl(self) -> Tensor:
        """KL(q || p) summed over the Bayesian parameters (scalar; 0 if there are none)."""
        total = self.embedding.linear.weight.new_zeros(())
        for layer in self.fc:
            if isinstance(layer, BayesLinear):
                total = total + layer.kl()
        return total

    def bayes_layers(self) -> list[BayesLinear]:
        """The Bayesian layers, input side first."""
        return [layer for layer in self.fc if isinstance(layer, BayesLinear)]
