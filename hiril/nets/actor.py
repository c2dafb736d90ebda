"""Deterministic TD3-style actor pi_phi(s) in [-1, 1]^A (Table A1: FC 256, 128, 64, 2)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from hiril.nets.trunk import check_hidden, init_module_, make_obs_encoder, mlp

__all__ = ["Actor"]


class Actor(nn.Module):
    """obs [B, *obs_shape] -> tanh action [B, act_dim]; conv (6,16) encoder for BEV obs."""

    def __init__(
        self,
        obs_shape: tuple[int, ...],
        act_dim: int,
        hidden: Sequence[int] = (256, 128, 64),
        conv_channels: Sequence[int] = (6, 16),
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(act_dim, int) or act_dim < 1:
            raise ValueError(f"act_dim={act_dim!r} must be a positive int")
        self.obs_shape = tuple(int(s) for s in obs_shape)
        self.act_dim = act_dim
        self.encoder, feat_dim = make_obs_encoder(self.obs_shape, conv_channels)
        self.net = mlp(feat_dim, check_hidden(hidden), act_dim)
        init_module_(self, generator)

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.net(self.encoder(obs)))  # [B, A]
