"""Sampling distributions over the replay storage (Dopamine-style: storage + injected sampler).

Both samplers implement the same small protocol; the buffer calls ``on_add`` when
it writes slots, ``sample`` to draw a batch, ``update`` with new priorities.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hiril.replay.priorities import importance_weights
from hiril.replay.sumtree import SumTree

__all__ = ["Sampler", "PrioritizedSampler", "UniformSampler"]


class Sampler(Protocol):
    """What a replay buffer needs from its sampler."""

    draws_ranks: bool
    """True: ``sample`` returns ranks 0..n_stored-1 that the buffer maps onto its slots
    (samplers without per-slot state); False: it returns slots (a sum tree's leaves)."""

    def on_add(self, indices: np.ndarray) -> None: ...
    def sample(self, n_stored: int, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]: ...
    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None: ...
    def state_dict(self) -> dict: ...
    def load_state_dict(self, state: dict) -> None: ...


class UniformSampler:
    """Uniform sampling with replacement; weights are all 1, priorities are ignored.

    Draws ranks 0..n_stored-1 (``draws_ranks``); the buffer maps them onto its slots."""

    draws_ranks = True

    def on_add(self, indices: np.ndarray) -> None:
        return None

    def sample(self, n_stored: int, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        idx = rng.integers(0, n_stored, size=batch_size, dtype=np.int64)  # [B]
        return idx, np.ones(batch_size, dtype=np.float64)

    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        return None

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        return None


class PrioritizedSampler:
    """Proportional PER: P(i) = k_i^alpha / sum_j k_j^alpha (Eq. (26)), stratified draws.

    New slots get the largest priority seen so far (Schaul et al.), so every
    transition is replayed at least once with high probability before its TD
    error is known. IS weights are normalised by their maximum over the batch
    (``weight_norm="batch"``, as Dopamine does) or over the whole buffer
    (``"buffer"``, as OpenAI baselines does). With the paper's alpha = beta = 1 and
    eps = 1e-3 the buffer-wide maximum comes from the smallest priority and shrinks
    every weight (measured: mean weight ~0.007 after 20 updates), hence "batch".
    """

    draws_ranks = False  # indices are slots (empty slots have zero mass)

    def __init__(self, capacity: int, alpha: float, beta: float, eps: float, weight_norm: str = "batch") -> None:
        if weight_norm not in ("batch", "buffer"):
            raise ValueError(f"weight_norm must be 'batch' or 'buffer', got {weight_norm!r}")
        self.weight_norm = weight_norm
        if alpha < 0:
            raise ValueError(f"alpha must be >= 0 (0 = uniform), got {alpha}")
        if beta < 0:
            raise ValueError(f"beta must be >= 0 (0 = no IS correction), got {beta}")
        if eps <= 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        self.alpha, self.beta, self.eps = float(alpha), float(beta), float(eps)
        self.tree = SumTree(capacity)
        self.max_priority = 1.0  # k of a fresh transition, before the power alpha

    def on_add(self, indices: np.ndarray) -> None:
        self.tree.update(np.asarray(indices, dtype=np.int64), self.max_priority**self.alpha)

    def sample(self, n_stored: int, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        total = self.tree.total
        # Stratified: one uniform draw inside each of batch_size equal segments of [0, total).
        u = rng.random(batch_size)  # [B]
        values = (np.arange(batch_size) + u) * (total / batch_size)  # [B]
        idx = self.tree.find(values)  # [B]
        # find() never lands on a zero-mass leaf (empty or padding slots), so every index is a stored slot.
        prob = self.tree.get(idx) / total  # [B]
        if self.weight_norm == "batch":
            min_prob = float(prob.min())
        else:
            stored = self.tree.nodes[self.tree.n_leaves : self.tree.n_leaves + self.tree.capacity]
            min_prob = float(stored[stored > 0].min()) / total
        weights = importance_weights(prob, n_stored, self.beta, min_prob)  # [B]
        return idx, weights

    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """priorities: the k_i of Eq. (27)/(28) (already including eps), float [B] > 0."""
        k = np.asarray(priorities, dtype=np.float64)
        if np.any(~np.isfinite(k)) or np.any(k <= 0):
            raise ValueError("priorities must be finite and > 0 (Eq. (27) adds eps); got a bad value")
        self.tree.update(np.asarray(indices, dtype=np.int64), k**self.alpha)
        self.max_priority = max(self.max_priority, float(k.max()))

    def state_dict(self) -> dict:
        return {"tree": self.tree.state_dict(), "max_priority": self.max_priority}

    def load_state_dict(self, state: dict) -> None:
        self.tree.load_state_dict(state["tree"])
        self.max_priority = float(state["max_priority"])
