"""NumPy forward passes of the actor and the BIQN critic for the per-step inference.

The gate (embedded and distributed) calls pi(s) and DU(s, a) on one to a few states per
step. At that size torch spends its time in dispatch and nn.Module plumbing, not in
arithmetic, so the same formulas in NumPy take about half the time, also right after the
process slept, which is the gate's case (`python bench/biqn.py --obs-dim 66`; figures in
docs/benchmarks.md and docs/biqn.md).

:class:`FastPolicy` holds *views* of the torch parameters (``Tensor.numpy()`` shares their
memory), so optimizer steps and ``load_state_dict`` (both in place) are seen without a copy;
:meth:`FastPolicy.valid` tells when a parameter was replaced or moved (``.to()``, a new
Parameter), and the agents then build a new mirror.
Only flat (kinematic) observations on the CPU are supported (:func:`supports`); everything
else keeps the torch path. The formulas are those of hiril.nets.actor / critic / bayes /
embedding, line for line; tests/nets/test_fast.py checks both give the same numbers for the
same tau and weight samples.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from hiril.nets.bayes import BayesLinear

__all__ = ["FastPolicy", "supports", "MAX_ROWS"]

MAX_ROWS = 32
"""Batches up to this many states take the NumPy path (above it torch's kernels win)."""


def supports(actor: nn.Module, critic: nn.Module | None) -> bool:
    """Whether :class:`FastPolicy` can mirror these nets: flat obs, CPU, float32, known layout."""
    from hiril.nets.critic import BIQNCritic

    nets = [actor] + ([critic] if critic is not None else [])
    if any(not isinstance(n.encoder, nn.Flatten) or len(n.obs_shape) != 1 for n in nets):
        return False
    if critic is not None and (not isinstance(critic, BIQNCritic)
                               or not any(isinstance(m, BayesLinear) for m in critic.fc)):
        return False  # plain IQN (no weight samples) keeps the torch path
    return all(p.device.type == "cpu" and p.dtype == torch.float32 for n in nets for p in n.parameters())


def _softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(np.float32(0.0), x)  # = log(1 + e^x), stable like F.softplus


class FastPolicy:
    """NumPy mirror of ``actor`` (and of a BIQN ``critic``, when given) for small batches."""

    def __init__(self, actor: nn.Module, critic: nn.Module | None = None) -> None:
        if not supports(actor, critic):
            raise ValueError("FastPolicy needs a flat-observation actor (and BIQN critic) on the CPU in float32")
        self._held: list[tuple[dict, str, torch.Tensor, int]] = []  # (module._parameters, name, tensor, data_ptr)
        lin = [m for m in actor.net if isinstance(m, nn.Linear)]
        self._actor = [(self._view(m, "weight").T, self._view(m, "bias")) for m in lin]  # x @ W^T + b
        self._actor_layers = tuple(w.T for w, _ in self._actor), tuple(b for _, b in self._actor)
        self._du_layers: tuple | None = None
        self.has_critic = critic is not None
        if critic is None:
            return
        self.merge_index = critic.merge_index
        self._fc: list[tuple] = []
        for layer in critic.fc:
            if isinstance(layer, BayesLinear):
                self._fc.append(("bayes", *(self._view(layer, n) for n in ("weight_mu", "weight_rho", "bias_mu",
                                                                            "bias_rho"))))
            else:
                self._fc.append(("fc", self._view(layer, "weight").T, self._view(layer, "bias")))
        emb = critic.embedding
        self._emb = (self._view(emb.linear, "weight").T, self._view(emb.linear, "bias"))
        self._pi_i = (math.pi * np.arange(1, emb.n_cos + 1)).astype(np.float32)  # pi * i, i = 1..n_cos
        *trunk, head = self._fc  # the layout hiril.gate.compiled.du computes, or none
        if (self.merge_index == len(trunk) and head[0] == "bayes" and head[1].shape[0] == 1
                and all(spec[0] == "fc" for spec in trunk)):
            self._du_layers = (self._pi_i, self._emb[0].T, self._emb[1], tuple(spec[1].T for spec in trunk),
                               tuple(spec[2] for spec in trunk), *head[1:])

    def _view(self, module: nn.Module, name: str) -> np.ndarray:
        t = module._parameters[name]  # the dict nn.Module keeps them in: a cheap identity check in valid()
        self._held.append((module._parameters, name, t, t.data_ptr()))
        return t.detach().numpy()  # shares the tensor's memory

    def valid(self) -> bool:
        """False once a parameter was replaced or moved (``.to()``, a new Parameter): stale views."""
        for params, name, t, ptr in self._held:
            if params.get(name) is not t or t.data_ptr() != ptr:
                return False
        return True

    def actor(self, obs: np.ndarray) -> np.ndarray:
        """pi(s) = tanh(MLP(obs)): obs [B, D] float32 -> [B, A] float32 (hiril.nets.actor.Actor.forward)."""
        h = obs
        last = len(self._actor) - 1
        for i, (w, b) in enumerate(self._actor):
            h = h @ w + b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return np.tanh(h)

    def actor_layers(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """The actor's weights [out, in] and biases, views of the torch parameters (hiril.gate.compiled.actor)."""
        return self._actor_layers

    def du_layers(self) -> tuple | None:
        """The critic for hiril.gate.compiled.du, views of its parameters: (pi_i, embedding weight [d, n_cos]
        and bias, trunk weights [out, in], trunk biases, the Bayesian head's weight_mu, weight_rho [1, d],
        bias_mu, bias_rho [1]); None when its layout is not the one that kernel computes (a deterministic
        trunk, then the merge, then one Bayesian layer with one output)."""
        return self._du_layers

    def bayes_samples(self, n_theta: int, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """One (weight [M, out, in], bias [M, out]) draw theta_m = mu + sigma * eps per Bayesian layer
        (Eq. 11, as BayesLinear.sample), None for the deterministic ones."""
        out: list[tuple[np.ndarray, np.ndarray] | None] = []
        for spec, eps in zip(self._fc, self.bayes_eps(n_theta, rng)):
            if eps is None:
                out.append(None)
                continue
            _, w_mu, w_rho, b_mu, b_rho = spec
            out.append((w_mu + _softplus(w_rho) * eps[..., :-1], b_mu + _softplus(b_rho) * eps[..., -1]))
        return out

    def bayes_eps(self, n_theta: int, rng: np.random.Generator) -> list[np.ndarray | None]:
        """The standard normal draws eps [M, out, in + 1] (weights, then the bias in the last column) of
        :meth:`bayes_samples`, per layer in order (None for the deterministic ones)."""
        return [rng.standard_normal((n_theta, spec[1].shape[0], spec[1].shape[1] + 1), dtype=np.float32)
                if spec[0] == "bayes" else None for spec in self._fc]

    def critic_z(self, obs: np.ndarray, act: np.ndarray, taus: np.ndarray,
                 samples: list[tuple[np.ndarray, np.ndarray] | None]) -> np.ndarray:
        """Z [B, M, N] for obs [B, D], act [B, A], taus [N] shared by the batch (BIQNCritic.forward with
        shared taus) and the weight draws of :meth:`bayes_samples`."""
        w_e, b_e = self._emb
        phi = np.cos(taus[:, None].astype(np.float32) * self._pi_i) @ w_e + b_e  # [N, d] IQN cosine embedding
        np.maximum(phi, 0.0, out=phi)
        h = np.concatenate([obs, act], axis=1)  # [B, D + A]
        has_m = False
        last = len(self._fc) - 1
        for i, (spec, draw) in enumerate(zip(self._fc, samples)):
            if i == self.merge_index:
                h = h[..., None, :] * phi  # ([B,] [M,] 1, d) * (N, d): psi(s, a) * phi(tau)
            if draw is None:
                h = h @ spec[1] + spec[2]
            else:
                w, b = draw  # [M, out, in], [M, out]
                merged = i >= self.merge_index  # h has the tau axis N
                spec_in = ("bm" if has_m else "b") + ("n" if merged else "") + "i"
                h = np.einsum(f"{spec_in},moi->bm{'n' if merged else ''}o", h, w)
                h += b[None, :, None, :] if merged else b[None]
                has_m = True
            if i < last:
                np.maximum(h, 0.0, out=h)
        return h[..., 0]  # [B, M, N]
