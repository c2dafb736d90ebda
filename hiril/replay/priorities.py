"""TD and TDRD replay priorities (paper §5.2), D1/D2 membership, IS weights.

Pure numpy functions; the prioritized sampler stores ``k_i ** alpha`` in its sum tree.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "td_priority",
    "tdrd_priority",
    "RD_SCALE",
    "importance_weights",
    "sampling_probabilities",
]

#: Largest exponent allowed in the risk-difference term of Eq. (28) before exp();
#: exp(50) ~ 5e21 is still finite in float64 and sum-tree arithmetic stays exact
#: enough, exp(710) would overflow to inf.
MAX_RD_EXPONENT = 50.0


def td_priority(td_error: np.ndarray, eps: float) -> np.ndarray:
    """Eq. (27): k_i = |delta_i^TD| + eps.

    td_error: float [B]. For the distributional critic this is the TD error of
    the mean return, r + gamma * (1 - terminated) * Q-bar'(s', pi'(s')) - Q-bar(s, a).
    Returns float64 [B], every entry >= eps > 0.
    """
    if eps <= 0:
        raise ValueError(f"eps must be > 0 so every transition stays sampleable, got {eps}")
    td = np.asarray(td_error, dtype=np.float64)
    if np.any(~np.isfinite(td)):
        raise ValueError("td_error contains NaN/inf; check the critic's targets before updating priorities")
    return np.abs(td) + eps


RD_SCALE = 1.0
"""kappa of the scale-free risk difference in :func:`tdrd_priority`: the RD term lies in
[exp(-kappa), exp(kappa)] = [0.37, 2.7], next to TD errors of 0.01-30 (kappa = 3 made
human rows 98% of every batch on S0)."""


def tdrd_priority(
    td_error: np.ndarray,
    delta: np.ndarray,
    du_rl: np.ndarray,
    du_h: np.ndarray,
    eps: float,
    risk_difference: bool = True,
    rd_scale: float | None = RD_SCALE,
) -> np.ndarray:
    """Eq. (28): k_i^H = |delta_i^TD| + eps + [Delta_i = I] * exp(RD_i) for human rows.

    td_error, du_rl, du_h: float [B]; delta: bool [B] (True = human acted, D2).
    For RL samples (delta False) this equals Eq. (27). ``risk_difference=False``
    is the paper's "no RD" ablation (Eq. (27) for everyone).

    RD_i: Eq. (28) prints exp(DU(s, a_RL) - DU(s, a_H)), a difference in squared return units
    inside an exponential: on S0 those differences reach 40, one human row got priority 1.7e17,
    and since PER gives every new row the maximum priority, each batch was that row plus
    the newest ones (docs/hiril.md). By default (``rd_scale`` = kappa) the difference is made
    scale-free, RD = kappa (DU_RL - DU_H) / (|DU_RL| + |DU_H|), in [-kappa, kappa]: same sign and
    order as the printed term, bounded. ``rd_scale=None`` is Eq. (28) as printed (exponent
    clipped at MAX_RD_EXPONENT so it cannot overflow). Returns float64 [B].
    """
    base = td_priority(td_error, eps)  # [B]
    if not risk_difference:
        return base
    d = np.asarray(delta, dtype=bool)
    rl = np.asarray(du_rl, dtype=np.float64)
    h = np.asarray(du_h, dtype=np.float64)
    if not (d.shape == rl.shape == h.shape == base.shape):
        raise ValueError(f"shape mismatch: td {base.shape}, delta {d.shape}, du_rl {rl.shape}, du_h {h.shape}")
    diff = np.where(d, rl - h, 0.0)  # [B]; ignore whatever RL rows store in du_h
    if np.any(~np.isfinite(diff)):
        raise ValueError("DU values of human samples contain NaN/inf")
    if rd_scale is not None:
        if not rd_scale > 0:
            raise ValueError(f"rd_scale must be > 0 (or None for Eq. (28) as printed), got {rd_scale}")
        denom = np.where(d, np.abs(rl) + np.abs(h), 1.0)
        diff = rd_scale * np.divide(diff, denom, out=np.zeros_like(diff), where=denom > 1e-12)
    rd = np.where(d, np.exp(np.minimum(diff, MAX_RD_EXPONENT)), 0.0)  # [B] Eq. (28)
    return base + rd


def sampling_probabilities(priorities: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. (26) with Schaul's priority exponent: P(i) = k_i^alpha / sum_j k_j^alpha (float64 [N])."""
    mass = np.asarray(priorities, dtype=np.float64) ** alpha
    return mass / mass.sum()


def importance_weights(prob: np.ndarray, n: int, beta: float, min_prob: float) -> np.ndarray:
    """Schaul et al. IS weights w_i = (n * P(i))^-beta / max_j w_j.

    prob: float [B], sampling probabilities of the drawn items; n: number of
    stored transitions; min_prob: the smallest P(j) over the set the maximum is
    taken over (the batch, or the whole buffer), so the normaliser
    max_j w_j = (n * min_prob)^-beta and every weight lies in (0, 1]. Returns float64 [B].
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if min_prob <= 0:
        raise ValueError(f"min_prob must be > 0, got {min_prob}")
    p = np.asarray(prob, dtype=np.float64)
    return (p / min_prob) ** (-beta)  # == (n p)^-beta / (n p_min)^-beta
