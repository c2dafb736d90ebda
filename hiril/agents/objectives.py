"""Pure pieces of the agents' objectives that the nets package does not already provide.

The quantile Huber loss (Eq. 13, 15) and the actor loss (Eq. 32) live in
hiril.nets.losses; this module adds the D1/D2 pooling of Eq. (29), the TD3 twin-Q
target and loss, and the exploration schedule.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["pool_d1_d2", "pool_batch", "twin_q_target", "exploration_std", "smoothed_target_action",
           "smoothing_noise"]


def pool_d1_d2(per_sample: Tensor, is_human: Tensor, weights: Tensor) -> Tensor:
    """Eq. (29): E_{D1}[w l] + E_{D2}[w l], each expectation a mean over its own rows.

    per_sample [B] (with grad), is_human [B] bool (True = D2), weights [B] IS weights.
    An empty D1 or D2 contributes 0. With no human rows this is the plain weighted mean.
    """
    h = is_human.to(per_sample.dtype)  # [B]
    rl = 1.0 - h
    wl = weights * per_sample  # [B]
    return (wl * rl).sum() / rl.sum().clamp_min(1.0) + (wl * h).sum() / h.sum().clamp_min(1.0)


def pool_batch(per_sample: Tensor, is_human: Tensor, weights: Tensor) -> Tensor:
    """One expectation over the whole batch D = D1 u D2: mean(w l) (is_human unused)."""
    return (weights * per_sample).mean()


def twin_q_target(q1_next: Tensor, q2_next: Tensor, reward: Tensor, terminated: Tensor, gamma: float) -> Tensor:
    """TD3 clipped double-Q target y = r + gamma (1 - terminated) min(Q1', Q2'), all [B] -> [B].

    Truncated (time-limit) transitions bootstrap as usual; only terminated ones do not.
    """
    return reward + gamma * (1.0 - terminated.to(reward.dtype)) * torch.minimum(q1_next, q2_next)


def smoothing_noise(shape: tuple[int, ...] | torch.Size, generator: torch.Generator | None, like: Tensor) -> Tensor:
    """The N(0, I) draw of TD3's target policy smoothing, [B, A], on ``like``'s device and dtype."""
    return torch.randn(shape, generator=generator, device=like.device, dtype=like.dtype)


def smoothed_target_action(
    target_action: Tensor, noise_std: float, noise_clip: float, generator: torch.Generator | None,
    noise: Tensor | None = None,
) -> Tensor:
    """TD3 target policy smoothing: clip(pi'(s') + clip(N(0, std^2), -c, c), -1, 1), [B, A].
    ``noise`` [B, A] ~ N(0, I) drawn beforehand, else drawn here from ``generator``."""
    if noise_std <= 0:
        return target_action
    if noise is None:
        noise = smoothing_noise(target_action.shape, generator, target_action)
    noise = (noise * noise_std).clamp(-noise_clip, noise_clip)
    return (target_action + noise).clamp(-1.0, 1.0)


def exploration_std(step: int, start: float, end: float, decay_steps: int) -> float:
    """a_std of Eq. (21): linear decay from ``start`` to ``end`` over ``decay_steps`` env steps
    (Table A1: initial exploration 1, final 0.05), constant ``end`` afterwards."""
    if decay_steps <= 0:
        return end
    frac = min(max(step, 0) / decay_steps, 1.0)
    return start + frac * (end - start)
