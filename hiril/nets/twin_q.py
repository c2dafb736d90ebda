"""TD3 twin critic Q1, Q2 (Fujimoto et al. 2018) with the same widths as the BIQN critic."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from hiril.nets.trunk import check_hidden, init_module_, make_obs_encoder, mlp

__all__ = ["TwinQ"]


class TwinQ(nn.Module):
    """(obs [B, *obs_shape], act [B, A]) -> (q1 [B], q2 [B]); each Q has its own encoder."""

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
        hidden = check_hidden(hidden)
        self.obs_shape = tuple(int(s) for s in obs_shape)
        self.act_dim = act_dim
        self.encoder1, feat_dim = make_obs_encoder(self.obs_shape, conv_channels)
        self.encoder2, _ = make_obs_encoder(self.obs_shape, conv_channels)
        self.q1_net = mlp(feat_dim + act_dim, hidden, 1)
        self.q2_net = mlp(feat_dim + act_dim, hidden, 1)
        init_module_(self, generator)

    def q1(self, obs: Tensor, act: Tensor) -> Tensor:
        """Q1 only (TD3's actor loss) -> [B]."""
        return self.q1_net(torch.cat([self.encoder1(obs), act], dim=-1)).squeeze(-1)

    def forward(self, obs: Tensor, act: Tensor) -> tuple[Tensor, Tensor]:
        q2 = self.q2_net(torch.cat([self.encoder2(obs), act], dim=-1)).squeeze(-1)
        return self.q1(obs, act), q2  # [B], [B]
