"""Pure loss functions: BIQN quantile Huber loss (Eq. 13, 15), KL term, HiRIL actor loss (Eq. 32).

Normalisation of the BIQN loss (same as Dopamine's IQN agent): for each sample b and
weight sample m, SUM over the N predicted quantiles tau_i and MEAN over the N' target
quantiles tau'_j, then MEAN over the M weight samples:

    L_b = 1/M sum_m sum_i 1/N' sum_j rho^{tau_i}_kappa( delta_b^{tau_i, tau'_j}(theta_m) )   # Eq. (15)

i.e. Eq. (15)'s "1/N sum_{i,j}" with N = N' (the paper's 1/N counts target samples), and
rho^tau_kappa(u) = |tau - 1{u < 0}| * Huber_kappa(u) / kappa (the 1/kappa as in IQN/Dopamine).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

__all__ = [
    "BIQNLoss",
    "BIQNNoise",
    "biqn_critic_loss",
    "biqn_critic_terms",
    "biqn_td_target",
    "draw_biqn_noise",
    "hiril_actor_loss",
    "huber",
    "quantile_huber_loss",
]


def huber(u: Tensor, kappa: float) -> Tensor:
    """Huber_kappa(u) = u^2 / 2 if |u| <= kappa else kappa * (|u| - kappa / 2); elementwise."""
    abs_u = u.abs()
    return torch.where(abs_u <= kappa, 0.5 * u * u, kappa * (abs_u - 0.5 * kappa))


class _QuantileHuber(torch.autograd.Function):
    """Per-sample Eq. (15) loss with an analytic backward.

    d rho / d u = |tau - 1{u<0}| * clamp(u, -kappa, kappa) / kappa, and u = target - pred, so
    the gradient w.r.t. z_pred needs only g = sum_j |tau_i - 1{u<0}| clamp(u_ij) ([B, M, N]):
    the [B, M, N, N'] pair tensor is never kept for backward, and no autograd graph is
    built over it (this was about a third of the critic update cost, docs/biqn.md).
    """

    @staticmethod
    def forward(ctx, z_pred: Tensor, z_target: Tensor, taus: Tensor, kappa: float) -> Tensor:  # type: ignore[override]
        b, m, n = z_pred.shape
        n_target = z_target.shape[2]
        # Layout quantiles x (batch*M) so every broadcast is over an outer dim and the inner,
        # contiguous dim is long (B*M): ~3x faster elementwise ops on CPU than [B, M, N, N'].
        pred = z_pred.permute(2, 0, 1).reshape(n, 1, b * m)  # N x 1 x BM
        target = z_target.permute(2, 0, 1).reshape(1, n_target, b * m)  # 1 x N' x BM
        t = taus.t().unsqueeze(-1).expand(n, b, m).reshape(n, 1, b * m)  # N x 1 x BM
        u = target - pred  # Eq. (13) delta_ij:        N x N' x BM
        c = u.clamp(-kappa, kappa)  # Huber'(u)
        # |tau - 1{u<0}| * c  =  (1 - tau) * c + (2 tau - 1) * relu(c)   (c has the sign of u)
        g = c * (1.0 - t)
        g.addcmul_(torch.relu(c), 2.0 * t - 1.0)  # N x N' x BM
        # Huber(u) = c * (u - c / 2); sum over j and i, then mean over j (1/N') and m (1/M).
        # In place on u (not needed after): the same kernels as out of place, bitwise, fewer allocations.
        rho_sum = u.add_(c, alpha=-0.5).mul_(g).sum(dim=(0, 1))  # BM
        ctx.save_for_backward(g.sum(dim=1))  # N x BM
        ctx.shape = (b, m, n)
        ctx.scale = 1.0 / (kappa * n_target * m)
        return rho_sum.view(b, m).sum(dim=1) * ctx.scale  # batch

    @staticmethod
    def backward(ctx, grad_out: Tensor):  # type: ignore[override]
        (g_sum,) = ctx.saved_tensors  # N x BM
        b, m, n = ctx.shape
        grad = g_sum.view(n, b, m).permute(1, 2, 0)  # batch x M x N
        return grad * (grad_out * (-ctx.scale))[:, None, None], None, None, None


def quantile_huber_loss(
    z_pred: Tensor,
    z_target: Tensor,
    taus: Tensor,
    kappa: float = 1.0,
    weights: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Quantile Huber loss over M weight samples and N x N' quantile pairs, Eq. (13), (15).

    z_pred [B, M, N] (Z_{theta_m, tau_i}(s, a)), z_target [B, M, N'] (already
    r + gamma * (1 - done) * Z'_{theta_m, tau'_j}(s', a'); treated as a constant),
    taus [B, N] (the taus of z_pred), weights [B] (PER importance weights) or None.
    Returns (scalar loss = weighted mean over the batch of the per-sample loss,
    per-sample loss [B], not weighted, for priorities). Differentiable w.r.t. z_pred only.
    Per sample: 1/M sum_m sum_i 1/N' sum_j rho^{tau_i}_kappa(delta_ij(theta_m)).
    """
    if kappa <= 0:
        raise ValueError(f"kappa must be > 0, got {kappa}")
    if z_pred.dim() != 3 or z_target.dim() != 3 or z_pred.shape[:2] != z_target.shape[:2]:
        raise ValueError(
            f"z_pred must be [B, M, N] and z_target [B, M, N'] with the same B, M; "
            f"got {tuple(z_pred.shape)} and {tuple(z_target.shape)}"
        )
    if taus.shape != (z_pred.shape[0], z_pred.shape[2]):
        raise ValueError(f"taus must be [B, N] = {(z_pred.shape[0], z_pred.shape[2])}, got {tuple(taus.shape)}")
    per_sample = _QuantileHuber.apply(z_pred, z_target.detach(), taus.detach(), float(kappa))  # batch
    if weights is None:
        return per_sample.mean(), per_sample
    if weights.shape != per_sample.shape:
        raise ValueError(f"weights must be [B] = {tuple(per_sample.shape)}, got {tuple(weights.shape)}")
    return (weights * per_sample).mean(), per_sample


class BIQNLoss(NamedTuple):
    """Output of biqn_critic_loss."""

    loss: Tensor
    """Scalar to minimise: IS-weighted quantile Huber loss + kl_weight * KL."""
    per_sample: Tensor
    """[B] unweighted quantile Huber loss per transition (detached)."""
    td_error: Tensor
    """[B] mean TD error Q-bar-target - Q-bar(s, a) over all samples (detached), for Eq. (27)."""
    quantile_loss: Tensor
    """Scalar weighted quantile Huber part (detached)."""
    kl: Tensor
    """Scalar KL(q || p) (detached)."""


class BIQNNoise(NamedTuple):
    """The random draws of one BIQN critic loss (:func:`draw_biqn_noise`), as inputs: a compiled
    update (``AgentConfig.compile``) cannot take a torch.Generator into its graph."""

    taus_next: Tensor
    """[B, N'] taus of the target critic (a stride-0 view with shared taus)."""
    eps_next: list[Tensor]
    """The target critic's weight noise (BIQNCritic.draw)."""
    taus: Tensor
    """[B, N] taus of the online critic."""
    eps: list[Tensor]
    """The online critic's weight noise."""


def draw_biqn_noise(critic: torch.nn.Module, target_critic: torch.nn.Module, batch: int, n_theta: int, n_tau: int,
                    generator: torch.Generator | None) -> BIQNNoise:
    """The draws of :func:`biqn_critic_terms` from ``generator``, in the order it has always taken
    them (target taus, target weights, online taus, online weights), so a run's numbers do not
    depend on whether they were drawn here or inside the critics."""
    taus_next = target_critic.sample_taus(batch, n_tau, generator)
    eps_next = target_critic.draw(n_theta, generator)
    taus = critic.sample_taus(batch, n_tau, generator)
    return BIQNNoise(taus_next, eps_next, taus, critic.draw(n_theta, generator))


@torch.no_grad()
def biqn_td_target(
    target_critic: torch.nn.Module,
    reward: Tensor,
    next_obs: Tensor,
    next_act: Tensor,
    done: Tensor,
    gamma: float,
    n_theta: int,
    n_tau: int,
    generator: torch.Generator | None = None,
    noise: tuple[Tensor, list[Tensor]] | None = None,
) -> Tensor:
    """r + gamma * (1 - done) * Z_{theta_m^-, tau'_j}(s', a') -> [B, M, N'] (Eq. 13 target).

    reward, done [B] (done = terminated, not truncated); next_act [B, A] from the caller
    (target actor, with TD3 smoothing noise if wanted); ``noise`` = (taus [B, N'], weight noise)
    drawn beforehand, else drawn here from ``generator``.
    """
    if noise is None:
        noise = (target_critic.sample_taus(next_obs.shape[0], n_tau, generator), target_critic.draw(n_theta, generator))
    taus_next, eps_next = noise  # [B, N']
    z_next = target_critic(next_obs, next_act, taus_next, n_theta, eps=eps_next)  # [B, M, N']
    not_done = (1.0 - done.to(z_next.dtype))[:, None, None]
    return reward.to(z_next.dtype)[:, None, None] + gamma * not_done * z_next


class BIQNTerms(NamedTuple):
    """Output of biqn_critic_terms: the per-transition parts an agent pools (Eq. 29) itself."""

    per_sample: Tensor
    """[B] quantile Huber loss per transition (Eq. 15; with grad)."""
    kl: Tensor
    """Scalar KL(q || p) of the Bayesian layers (with grad)."""
    td_error: Tensor
    """[B] mean target minus Q-bar(s, a) (detached), for Eq. (27)."""
    q_bar: Tensor
    """[B] Q-bar(s, a) = mean of Z over weight and tau samples (detached)."""
    target_mean: Tensor
    """[B] mean of the (truncated) target samples (detached)."""


def biqn_critic_terms(
    critic: torch.nn.Module,
    target_critic: torch.nn.Module,
    obs: Tensor,
    act: Tensor,
    reward: Tensor,
    next_obs: Tensor,
    next_act: Tensor,
    done: Tensor,
    gamma: float,
    n_theta: int,
    n_tau: int,
    kappa: float,
    target_drop: int = 0,
    generator: torch.Generator | None = None,
    noise: BIQNNoise | None = None,
) -> BIQNTerms:
    """The BIQN critic's Eq. (13) target and Eq. (15) loss per transition: what training runs
    (DistributionalAgent._critic_step pools it over D1 and D2, Eq. 29).

    act is the action actually executed (a_RL for D1, a_H for D2, Eq. 30-31). ``target_drop`` > 0
    keeps the N' - target_drop lowest target samples per weight sample (TQC truncation; 0 = Eq. 13
    as printed). ``noise``: the draws of :func:`draw_biqn_noise`, else drawn here from ``generator``."""
    if noise is None:
        noise = draw_biqn_noise(critic, target_critic, obs.shape[0], n_theta, n_tau, generator)
    # Eq. (13) target, treated as a constant.                 batch x M x N'
    target = biqn_td_target(target_critic, reward, next_obs, next_act, done, gamma, n_theta, n_tau,
                            noise=(noise.taus_next, noise.eps_next))
    if target_drop > 0:
        target = target.sort(dim=-1).values[..., : n_tau - target_drop]  # batch x M x (N' - d)
    taus = noise.taus  # batch x N
    z = critic(obs, act, taus, n_theta, eps=noise.eps)  # batch x M x N
    _, per_sample = quantile_huber_loss(z, target, taus, kappa, None)  # [B], with grad
    q_bar = z.detach().mean(dim=(1, 2))  # [B]
    target_mean = target.mean(dim=(1, 2))  # [B]
    return BIQNTerms(per_sample, critic.kl(), target_mean - q_bar, q_bar, target_mean)


def biqn_critic_loss(
    critic: torch.nn.Module,
    target_critic: torch.nn.Module,
    obs: Tensor,
    act: Tensor,
    reward: Tensor,
    next_obs: Tensor,
    next_act: Tensor,
    done: Tensor,
    gamma: float,
    weights: Tensor | None = None,
    n_theta: int | None = None,
    n_tau: int | None = None,
    kl_weight: float | None = None,
    generator: torch.Generator | None = None,
    target_drop: int = 0,
) -> BIQNLoss:
    """Full BIQN critic objective over one batch: :func:`biqn_critic_terms` as one IS-weighted mean
    (Eq. 15) + kl_weight * KL. Defaults for n_theta, n_tau, kl_weight and kappa come from
    critic.config (BIQNConfig)."""
    cfg = critic.config
    m = cfg.k_theta if n_theta is None else n_theta
    n = cfg.k_tau if n_tau is None else n_tau
    beta = cfg.kl_weight if kl_weight is None else kl_weight
    t = biqn_critic_terms(critic, target_critic, obs, act, reward, next_obs, next_act, done, gamma, m, n, cfg.kappa,
                          target_drop, generator)
    w = torch.ones_like(t.per_sample) if weights is None else weights
    if w.shape != t.per_sample.shape:
        raise ValueError(f"weights must be [B] = {tuple(t.per_sample.shape)}, got {tuple(w.shape)}")
    q_loss = (w * t.per_sample).mean()
    loss = q_loss + beta * t.kl if beta > 0 else q_loss
    return BIQNLoss(loss, t.per_sample.detach(), t.td_error, q_loss.detach(), t.kl.detach())


def hiril_actor_loss(
    q_pi: Tensor,
    pi_action: Tensor,
    human_action: Tensor,
    is_human: Tensor,
    bc_weight: float,
    q_normalize: bool = False,
) -> Tensor:
    """Eq. (32): E_{D1}[-Q-bar(s, pi(s))] + lambda * E_{D2}[||pi(s) - a_H||^2] (scalar).

    q_pi [B] = Q-bar(s, pi(s)) (Eq. 14), pi_action / human_action [B, A], is_human [B] bool
    (True = transition from D2, a human-corrected one). An empty D1 or D2 part contributes 0.

    q_normalize: divide the Q term by mean |Q-bar(s, pi(s))| over the batch (no gradient
    through the scale), as TD3+BC does (Fujimoto & Gu, 2021). Eq. (32) adds a term in return
    units (|Q| ~ 10-60 here) to one in squared action units (~1e-3-1e-1), so with any fixed
    lambda the balance drifts with the return scale and, with lambda = 1, BC has no
    measurable effect (docs/results/s0-fixed-tau: the actor collapses once takeovers
    stop). Normalised, lambda is a scale-free trade-off. Adam is invariant to a constant
    loss scale, so without BC rows this changes nothing.
    """
    if bc_weight < 0:
        raise ValueError(f"bc_weight (lambda of Eq. 32) must be >= 0, got {bc_weight}")
    h = is_human.to(q_pi.dtype)  # [B]
    rl = 1.0 - h
    rl_term = -(q_pi * rl).sum() / rl.sum().clamp_min(1.0)  # Eq. (32), first term
    if q_normalize:
        rl_term = rl_term / q_pi.detach().abs().mean().clamp_min(1e-6)
    bc = ((pi_action - human_action) ** 2).sum(dim=-1)  # [B]
    bc_term = (bc * h).sum() / h.sum().clamp_min(1.0)
    return rl_term + bc_weight * bc_term
