"""IQN cosine embedding of quantile fractions tau (Dabney et al. 2018a, Eq. 4 of the IQN paper).

phi_j(tau) = ReLU( sum_{i=1}^{n_cos} cos(pi * i * tau) * w_ij + b_j ).
Like Dopamine, i runs 1..n_cos (i = 0 would only add a constant, which the bias covers).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

__all__ = ["CosineEmbedding", "cosine_features"]


def cosine_features(taus: Tensor, n_cos: int) -> Tensor:
    """taus [...] -> cos(pi * i * tau) for i = 1..n_cos, shape [..., n_cos]."""
    i = torch.arange(1, n_cos + 1, device=taus.device, dtype=taus.dtype)  # [n_cos]
    return torch.cos(taus.unsqueeze(-1) * (math.pi * i))  # [..., n_cos]


class CosineEmbedding(nn.Module):
    """taus [B, N] -> phi(tau) [B, N, dim] (deterministic layer; see docs/biqn.md)."""

    def __init__(self, n_cos: int, dim: int) -> None:
        super().__init__()
        if n_cos < 1 or dim < 1:
            raise ValueError(f"CosineEmbedding needs n_cos >= 1 and dim >= 1, got n_cos={n_cos}, dim={dim}")
        self.n_cos = n_cos
        self.linear = nn.Linear(n_cos, dim)

    def forward(self, taus: Tensor) -> Tensor:
        return torch.relu(self.linear(cosine_features(taus, self.n_cos)))  # [B, N, dim]
