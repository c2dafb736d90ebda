"""TD and TDRD replay priorities (paper §5.2), D1/D2 membership, IS weights.

Pure numpy functions; the prioritized sampler stores ``k_i ** alpha`` in its sum tree.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "td_priority",
    "tdrd_priority",
    "is_human",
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


def tdrd_priority(
    td_error: np.ndarray,
    delta: np.ndarray,
    du_rl: np.ndarray,
    du_h: np.ndarray,
    eps: float,
    risk_difference: bool = True,
) -> np.ndarray:
    """Eq. (28): k_i^H = |delta_i^TD| + eps + [Delta_i = I] * exp(DU(s_i, a_i^RL) - DU(s_i, a_i^H)).

    td_error, du_rl, du_h: float [B]; delta: bool [B] (True = human acted, D2).
    For RL samples (delta False) this equals Eq. (27). ``risk_difference=False``
    is the paper's "no RD" ablation (Eq. (27) for everyone). The exponent is
    clipped at MAX_RD_EXPONENT so a badly scaled DU cannot overflow to inf.
    Returns float64 [B].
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
    rd = np.where(d, np.exp(np.minimum(diff, MAX_RD_EXPONENT)), 0.0)  # [B]
    return base + rd


def is_human(delta: np.ndarray) -> np.ndarray:
    """D2 membership: True where the human acted (Delta_i = I); D1 = ~is_human."""
    return np.asarray(delta, dtype=bool)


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
