"""Array-backed sum tree for proportional prioritized replay (Schaul et al., 2016).

Leaves hold the sampling masses p_i = k_i^alpha of Eq. (26); every internal node
holds the sum of its two children, so the root is sum_i p_i and a prefix-sum
search finds the leaf that owns a value in O(log n).

Layout (``capacity`` leaves are padded up to a power of two, ``n_leaves``)::

    nodes[1]                         root, the total mass
    nodes[2], nodes[3]               its children
    ...
    nodes[n_leaves + i]              leaf i (i < capacity are real slots)

``nodes[0]`` is unused, so the children of node j are 2j and 2j + 1. All
operations are vectorised over a batch of indices / values with numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SumTree"]


class SumTree:
    """Fixed-capacity sum tree over float64 masses (all >= 0 and finite)."""

    def __init__(self, capacity: int) -> None:
        if not isinstance(capacity, (int, np.integer)) or isinstance(capacity, bool):
            raise TypeError(f"capacity must be an int, got {type(capacity).__name__}")
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.n_leaves = 1 << max(0, (self.capacity - 1).bit_length())  # next power of two
        self.depth = self.n_leaves.bit_length() - 1  # number of levels below the root
        self.nodes = np.zeros(2 * self.n_leaves, dtype=np.float64)

    # ------------------------------------------------------------------ queries
    @property
    def total(self) -> float:
        """Sum of all leaf masses (the root)."""
        return float(self.nodes[1])

    def get(self, index: np.ndarray | int) -> np.ndarray:
        """Leaf masses at ``index`` (int or int array [B]) -> float64 [B] (or scalar array)."""
        idx = self._check_index(index)
        return self.nodes[self.n_leaves + idx].copy()

    def leaves(self) -> np.ndarray:
        """All ``capacity`` leaf masses, float64 [capacity] (a copy)."""
        return self.nodes[self.n_leaves : self.n_leaves + self.capacity].copy()

    def find(self, values: np.ndarray) -> np.ndarray:
        """Leaf index owning each prefix-sum value.

        values: float [B], each in [0, total). Returns int64 [B] with, for each v,
        the smallest i such that sum(p_0..p_i) > v. Values at or past the total
        (round-off) are clamped onto the last leaf with non-zero mass.
        """
        v = np.asarray(values, dtype=np.float64).copy()  # [B]
        if v.ndim != 1:
            raise ValueError(f"values must be 1-D, got shape {v.shape}")
        if self.total <= 0.0:
            raise ValueError("cannot sample from a sum tree whose total mass is 0; add priorities first")
        if np.any(~np.isfinite(v)) or np.any(v < 0):
            raise ValueError("values must be finite and >= 0")
        nodes = self.nodes
        node = np.ones(v.shape[0], dtype=np.int64)  # [B], start at the root
        for _ in range(self.depth):
            left = node << 1
            left_mass = nodes[left]
            go_right = v >= left_mass
            # Never descend into an empty right subtree because of round-off.
            go_right &= nodes[left | 1] > 0.0
            v -= left_mass * go_right  # v - left_mass where going right, v - 0.0 = v (exactly) elsewhere
            node = left | go_right
        return node - self.n_leaves

    # ------------------------------------------------------------------ updates
    def update(self, index: np.ndarray | int, mass: np.ndarray | float) -> None:
        """Set leaf masses and refresh every ancestor.

        index: int or int [B] (duplicates: the last one wins, as in sequential
        assignment); mass: float or float [B], finite and >= 0.
        """
        idx = np.atleast_1d(self._check_index(index))
        m = np.broadcast_to(np.asarray(mass, dtype=np.float64), idx.shape).copy()
        if np.any(~np.isfinite(m)) or np.any(m < 0):
            raise ValueError(f"sum-tree masses must be finite and >= 0, got {m[~np.isfinite(m) | (m < 0)][:4]}")
        node = idx + self.n_leaves
        self.nodes[node] = m  # numpy fancy assignment: last duplicate wins
        # One level at a time, bottom up. A parent shared by several updated leaves is written once per
        # leaf, each time with the same sum of its (already final) children, so no de-duplication is
        # needed: cheaper than np.unique per level, and the same sums.
        nodes = self.nodes
        parents = node >> 1
        for _ in range(self.depth):
            left = parents << 1
            nodes[parents] = nodes[left] + nodes[left | 1]
            parents >>= 1

    def state_dict(self) -> dict:
        """The leaf masses (the inner nodes are rebuilt on load)."""
        return {"capacity": self.capacity, "leaves": self.leaves()}

    def load_state_dict(self, state: dict) -> None:
        """Restore from :meth:`state_dict`; the capacity must match."""
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"sum-tree capacity mismatch: checkpoint {state['capacity']}, tree {self.capacity}")
        leaves = np.asarray(state["leaves"], dtype=np.float64)
        self.nodes[:] = 0.0
        self.nodes[self.n_leaves : self.n_leaves + self.capacity] = leaves
        for level_start in (1 << d for d in range(self.depth - 1, -1, -1)):
            j = np.arange(level_start, 2 * level_start)
            self.nodes[j] = self.nodes[2 * j] + self.nodes[2 * j + 1]

    # ------------------------------------------------------------------ helpers
    def _check_index(self, index: np.ndarray | int) -> np.ndarray:
        idx = np.asarray(index)
        if not np.issubdtype(idx.dtype, np.integer):
            raise TypeError(f"sum-tree indices must be integers, got dtype {idx.dtype}")
        if np.any(idx < 0) or np.any(idx >= self.capacity):
            raise IndexError(f"sum-tree index out of range [0, {self.capacity}): "
                             f"{idx[(idx < 0) | (idx >= self.capacity)][:4]}")
        return idx.astype(np.int64)
