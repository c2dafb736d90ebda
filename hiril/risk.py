"""Dual-mode uncertainty DU(s, a) = Var[Z_{theta,tau}(s, a)] (paper §4.2, Eq. 16-20) and ablations.

Estimator. z [B, M, N] holds f_{tau_j}(s, a; theta_i) on a CROSSED grid: M weight
samples theta_i, N quantile fractions tau_j, every theta paired with every tau (that is
how the critic computes them in one pass). Decompose f = mu + a(theta) + b(tau) + c(theta, tau)
(two-way ANOVA, all terms zero-mean and uncorrelated); Var[Z] = s_a + s_b + s_c + sigma_z,
epistemic = Var_theta E_tau f = s_a, aleatoric = E_theta Var_tau f + sigma_z = s_b + s_c + sigma_z.

Eq. (20) as printed, sigma_z + sum_ij f^2 - (mean f)^2, misses the 1/(M M') factor on the sum
(without it the "second moment" grows with M M'), and even with it the plug-in variance
1/(MM') sum (f - mean f)^2 is biased low on the crossed grid:
E[SST] = (M-1) N s_a + (N-1) M s_b + (MN-1) s_c, so the plug-in SST / (MN) under-counts
s_a by s_a / M, s_b by s_b / N and s_c by s_c / (MN) (and SST / (MN-1) is still biased). With the
mean squares MSA = SSA/(M-1), MSB = SSB/(N-1), MSE = SSE/((M-1)(N-1)), whose expectations
are N s_a + s_c, M s_b + s_c and s_c, the unbiased estimates are

    aleatoric = (SSB + SSE) / (M (N-1)) + sigma_z     (mean over theta of the unbiased var over tau)
    epistemic = (MSA - MSE) / N                      (unbiased; may dip slightly below 0 by noise)
    dual      = epistemic + aleatoric                 (law of total variance, exactly)

Derivation and the bias measurements are in docs/biqn.md.
"""

from __future__ import annotations

from enum import Enum

import numpy as np
import torch
from torch import Tensor

__all__ = ["DUMode", "du_from_samples", "dual_uncertainty", "return_variance"]


class DUMode(str, Enum):
    """Which part of Var[Z] the risk score uses (Fig. 6 ablations)."""

    DUAL = "dual"
    EPISTEMIC = "epistemic"
    ALEATORIC = "aleatoric"


def _as_mode(mode: DUMode | str) -> DUMode:
    try:
        return DUMode(mode)
    except ValueError:
        raise ValueError(f"mode={mode!r} is not one of {[m.value for m in DUMode]}") from None


def du_from_samples(z: Tensor, mode: DUMode | str = DUMode.DUAL, sigma_z: float = 0.0) -> Tensor:
    """z [B, M, N] (M theta samples x N tau samples, crossed) -> DU [B]. Eq. (16)-(20), unbiased.

    Needs N >= 2; dual and epistemic also need M >= 2. sigma_z (Eq. 18) is a variance and
    is added to dual and aleatoric.
    """
    mode = _as_mode(mode)
    if z.dim() != 3:
        raise ValueError(f"z must be [B, M, N] (batch x theta samples x tau samples), got {tuple(z.shape)}")
    if sigma_z < 0:
        raise ValueError(f"sigma_z={sigma_z} is a variance and must be >= 0")
    _, m, n = z.shape
    if n < 2:
        raise ValueError(f"DU needs >= 2 tau samples (got N={n}); use k_tau >= 2")
    if mode is not DUMode.ALEATORIC and m < 2:
        raise ValueError(f"{mode.value} DU needs >= 2 weight samples (got M={m}); use k_theta >= 2")
    if not z.requires_grad and z.device.type == "cpu" and z.numel() <= _NUMPY_MAX:
        # The gate's per-step case (a few rows): the same formulas in float64 NumPy, about 10x
        # less per-op overhead than torch on tensors this small (bench/biqn.py, DU latency).
        return torch.from_numpy(du_numpy(z.numpy().astype(np.float64), mode, sigma_z)).to(z.dtype)
    row = z.mean(dim=2, keepdim=True)  # tau-mean per theta        batch x M x 1
    within = z - row  # batch x M x N
    ss_within = within.square().sum(dim=(1, 2))  # SSB + SSE   batch
    aleatoric = ss_within / (m * (n - 1)) + sigma_z
    if mode is DUMode.ALEATORIC:
        return aleatoric
    col = z.mean(dim=1, keepdim=True)  # theta-mean per tau        batch x 1 x N
    grand = row.mean(dim=1, keepdim=True)  # batch x 1 x 1
    ss_a = n * (row - grand).square().sum(dim=(1, 2))  # SSA      batch
    ss_e = (within - col + grand).square().sum(dim=(1, 2))  # SSE  batch
    epistemic = (ss_a / (m - 1) - ss_e / ((m - 1) * (n - 1))) / n
    if mode is DUMode.EPISTEMIC:
        return epistemic
    return epistemic + aleatoric


_NUMPY_MAX = 8192  # elements of z up to which du_from_samples computes in NumPy (no grad, CPU)


def du_numpy(z: np.ndarray, mode: DUMode, sigma_z: float) -> np.ndarray:
    """du_from_samples on a float64 array [B, M, N] (same estimator, line for line)."""
    _, m, n = z.shape
    # Means as sum / count: what ndarray.mean computes (add.reduce, then one division), bit for bit,
    # without its Python-level wrapper (~5 us a call; this runs on every step of the gate).
    row = z.sum(axis=2, keepdims=True) / n
    within = z - row
    aleatoric = np.square(within).sum(axis=(1, 2)) / (m * (n - 1)) + sigma_z
    if mode is DUMode.ALEATORIC:
        return aleatoric
    col = z.sum(axis=1, keepdims=True) / m
    grand = row.sum(axis=1, keepdims=True) / m
    ss_a = n * np.square(row - grand).sum(axis=(1, 2))
    ss_e = np.square(within - col + grand).sum(axis=(1, 2))
    epistemic = (ss_a / (m - 1) - ss_e / ((m - 1) * (n - 1))) / n
    return epistemic if mode is DUMode.EPISTEMIC else epistemic + aleatoric


@torch.inference_mode()
def dual_uncertainty(
    critic: torch.nn.Module,
    obs: Tensor,
    act: Tensor,
    k_theta: int = 8,
    k_tau: int = 8,
    mode: DUMode | str = DUMode.DUAL,
    generator: torch.Generator | None = None,
    sigma_z: float | None = None,
) -> Tensor:
    """DU(s, a) [B] for a batch of state-action pairs, one critic pass, no grad.

    obs [B, *obs_shape], act [B, A]; K_theta weight samples x K_tau taus (Table A1: 8 x 8).
    sigma_z defaults to critic.config.sigma_z.
    """
    if sigma_z is None:
        sigma_z = float(getattr(critic.config, "sigma_z", 0.0))
    taus = critic.sample_taus(obs.shape[0], k_tau, generator)  # [B, K_tau]
    z = critic(obs, act, taus, k_theta, generator)  # [B, K_theta, K_tau]
    return du_from_samples(z, mode, sigma_z)


def return_variance(
    critic: torch.nn.Module,
    obs: Tensor,
    act: Tensor,
    k_tau: int = 32,
    k_theta: int = 1,
    generator: torch.Generator | None = None,
) -> Tensor:
    """HULA's risk measure: variance over taus of the return distribution -> [B].

    For a plain IQN critic (BIQNConfig(bayesian_layers=0)) use k_theta = 1; for a BIQN
    critic this is the aleatoric mode averaged over k_theta weight samples. No sigma_z.
    """
    return dual_uncertainty(critic, obs, act, k_theta, k_tau, DUMode.ALEATORIC, generator, sigma_z=0.0)
