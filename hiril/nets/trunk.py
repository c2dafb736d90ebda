"""Feature trunks shared by the actor, the twin-Q and the BIQN critic.

Two observation kinds (ARCHITECTURE.md §4): a flat kinematic vector, obs_shape = (D,),
and a channels-first BEV raster, obs_shape = (C, H, W), encoded by the paper's conv
trunk with (6, 16) channels (Table A1). The trunk is picked by len(obs_shape).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn

__all__ = ["BEVTrunk", "OutputSavingReLU", "init_module_", "make_obs_encoder", "mlp", "save_relu_outputs"]


def init_module_(module: nn.Module, generator: torch.Generator | None = None) -> None:
    """Re-initialise every Linear/Conv2d in `module` like PyTorch's default, from `generator`.

    PyTorch's own reset_parameters() draws from the global RNG; this draws the same
    distributions (Kaiming-uniform weights, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) biases)
    from the generator that is passed in, so a seeded generator gives identical nets.
    """
    for m in module.modules():
        if isinstance(m, (nn.Linear, nn.Conv2d)):
            nn.init.kaiming_uniform_(m.weight, a=math.sqrt(5), generator=generator)
            if m.bias is not None:
                fan_in = m.weight[0].numel()
                bound = 1.0 / math.sqrt(fan_in) if fan_in > 0 else 0.0
                nn.init.uniform_(m.bias, -bound, bound, generator=generator)


class _ReLUFromOutput(torch.autograd.Function):
    """relu(x) whose backward reads its float output: grad * sign(relu(x)) (= grad where x > 0, else 0,
    as torch.relu's; a zero comes out as -0.0 where the grad is negative, the same value)."""

    @staticmethod
    def forward(ctx: Any, x: Tensor) -> Tensor:  # type: ignore[override]
        y = torch.relu(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> Tensor:  # type: ignore[override]
        (y,) = ctx.saved_tensors
        return grad * torch.sign(y)


class OutputSavingReLU(nn.Module):
    """nn.ReLU with the backward of :class:`_ReLUFromOutput`, for compiled updates.

    Why: where a ReLU's input needs a gradient but no weight after it does (the critic inside the
    actor's loss, its parameters frozen), torch.compile's partitioner keeps a bool mask of each ReLU
    for the backward, and this torch's CPU code generation writes bool tensors far slower than float
    ones (docs/benchmarks.md has the measurement). Saving the float output instead avoids the masks."""

    def forward(self, x: Tensor) -> Tensor:
        return _ReLUFromOutput.apply(x)


def save_relu_outputs(module: nn.Module) -> nn.Module:
    """Swap every nn.ReLU in ``module`` (and the functional ReLU of modules that have a ``relu``
    attribute, e.g. BIQNCritic) for :class:`OutputSavingReLU`, in place; the same values and
    gradients. Used by ``AgentConfig.compile`` on the online critic (hiril.agents.base)."""
    for name, child in list(module.named_children()):
        if isinstance(child, nn.ReLU):
            setattr(module, name, OutputSavingReLU())
        else:
            save_relu_outputs(child)
    if "relu" in vars(module):
        module.relu = OutputSavingReLU()
    return module


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int | None = None) -> nn.Sequential:
    """Linear-ReLU stack in_dim -> hidden[0] -> ... -> hidden[-1] (-> out_dim, no activation)."""
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    if out_dim is not None:
        layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class BEVTrunk(nn.Module):
    """Paper conv trunk: Conv(C->6, 5x5, stride 2) - ReLU - Conv(6->16, 5x5, stride 2) - ReLU - flatten.

    obs [B, C, H, W] -> features [B, out_dim]; out_dim = 16 * H2 * W2 with
    H2 = ((H - 5) // 2 + 1 - 5) // 2 + 1 (e.g. 84x84 -> 16 x 18 x 18 = 5184).
    """

    def __init__(self, obs_shape: tuple[int, int, int], channels: Sequence[int] = (6, 16)) -> None:
        super().__init__()
        c, h, w = obs_shape
        layers: list[nn.Module] = []
        for ch in channels:
            layers += [nn.Conv2d(c, ch, kernel_size=5, stride=2), nn.ReLU()]
            c = ch
            h, w = (h - 5) // 2 + 1, (w - 5) // 2 + 1
            if h < 1 or w < 1:
                raise ValueError(
                    f"BEV raster {obs_shape} is too small for {len(channels)} 5x5/stride-2 convs; "
                    "use H, W >= 17"
                )
        self.net = nn.Sequential(*layers, nn.Flatten())
        self.out_dim = c * h * w

    def forward(self, obs: Tensor) -> Tensor:
        return self.net(obs)  # [B, out_dim]


def make_obs_encoder(obs_shape: tuple[int, ...], conv_channels: Sequence[int] = (6, 16)) -> tuple[nn.Module, int]:
    """(encoder, feature_dim) for obs_shape: identity-flatten for (D,), BEVTrunk for (C, H, W)."""
    shape = tuple(int(s) for s in obs_shape)
    if any(s < 1 for s in shape):
        raise ValueError(f"obs_shape {obs_shape} has a non-positive size; every dimension must be >= 1")
    if len(shape) == 1:
        return nn.Flatten(), shape[0]
    if len(shape) == 3:
        trunk = BEVTrunk(shape, conv_channels)  # type: ignore[arg-type]
        return trunk, trunk.out_dim
    raise ValueError(
        f"obs_shape {obs_shape} is neither (D,) (kinematic vector) nor (C, H, W) (BEV raster, channels first)"
    )


def check_hidden(hidden: Sequence[int], name: str = "hidden") -> tuple[int, ...]:
    """Validate a tuple of layer widths; returns it as a tuple of ints."""
    out = tuple(hidden)
    if len(out) == 0 or any((not isinstance(h, int)) or h < 1 for h in out):
        raise ValueError(f"{name}={hidden!r} must be a non-empty tuple of positive ints, e.g. (256, 128, 64)")
    return out
