"""Replay storage: the transition of Eq. (24) plus what the losses need.

Fixed-size ring of numpy arrays; sampling is delegated to a sampler
(prioritized by default, Table A2). ``terminated`` and ``truncated`` are kept
apart: bootstrapping uses (1 - terminated) only.

With ``ReplayConfig.human_capacity`` > 0 the storage holds two rings: slots
[0, capacity) for every transition the agent drove and [capacity, capacity +
human_capacity) for the human-driven (D2) ones, so that demonstrations are not
pushed out by the RL data recorded after them (not in the paper; see the field).
One sampler (one sum tree) spans both rings, so Eq. (26)-(28) are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import torch

from hiril.replay.sampler import PrioritizedSampler, Sampler, UniformSampler

__all__ = ["Transition", "ReplayBatch", "ReplayConfig", "ReplayBuffer"]


class Transition(NamedTuple):
    """One step, or a batch of B steps (every field then has a leading B axis).

    DU_i of Eq. (24) is ``du_rl``: the gate's score DU(s_t, a_t^RL) (Algorithm 1, line 6).
    Delta_i of Eq. (24) is ``delta`` (one flag; Delta = I when True, 0 when False).
    """

    obs: np.ndarray  # [*obs_shape]           s_t
    action: np.ndarray  # [A]                 a_t, the executed action (Eq. (22))
    reward: float | np.ndarray  # []          r_t used for learning (shaped, Eq. (25))
    next_obs: np.ndarray  # [*obs_shape]      s_{t+1}
    terminated: bool | np.ndarray  # []       MDP end (collision, off-road, goal): no bootstrap
    truncated: bool | np.ndarray  # []        time limit: bootstrap as usual
    delta: bool | np.ndarray  # []            True: the human acted (D2); False: RL (D1)
    a_rl: np.ndarray  # [A]                   the RL proposal pi(s) + noise (Eq. (21))
    a_h: np.ndarray  # [A]                    the human action (zeros when delta is False)
    du_rl: float | np.ndarray  # []           DU(s_t, a_t^RL)
    du_h: float | np.ndarray  # []            DU(s_t, a_t^H) (0 when delta is False)


class ReplayBatch(NamedTuple):
    """A sampled batch: Transition fields with a leading B axis, plus indices and IS weights."""

    obs: np.ndarray  # [B, *obs_shape]
    action: np.ndarray  # [B, A]
    reward: np.ndarray  # [B] float32
    next_obs: np.ndarray  # [B, *obs_shape]
    terminated: np.ndarray  # [B] bool
    truncated: np.ndarray  # [B] bool
    delta: np.ndarray  # [B] bool
    a_rl: np.ndarray  # [B, A]
    a_h: np.ndarray  # [B, A]
    du_rl: np.ndarray  # [B] float32
    du_h: np.ndarray  # [B] float32
    indices: np.ndarray  # [B] int64, slots to pass back to update_priorities
    weights: np.ndarray  # [B] float32, IS weights in (0, 1] (all 1 when uniform)


@dataclass(frozen=True)
class ReplayConfig:
    """Replay settings; defaults are the paper's Tables A1-A2."""

    capacity: int = 38_400
    """Number of transitions kept (Table A1); the oldest is overwritten first."""
    prioritized: bool = True
    """Sum-tree PER (Table A2) when True, uniform sampling when False."""
    alpha: float = 1.0
    """Priority factor: P(i) proportional to k_i^alpha (Table A2). 0 = uniform."""
    beta: float = 1.0
    """Sampling factor: IS weight exponent (Table A2). 0 = no correction."""
    eps: float = 1e-3
    """Offset epsilon of Eq. (27), keeps every priority > 0 (Table A2)."""
    weight_norm: Literal["batch", "buffer"] = "batch"
    """IS weights divided by their max over the batch ("batch", Dopamine) or over the
    whole buffer ("buffer", OpenAI baselines); see PrioritizedSampler."""
    human_capacity: int = 0
    """Extra slots kept for human-driven (D2) transitions, in a ring of their own: with > 0
    they are never overwritten by later RL transitions, only by newer human ones (DQfD,
    Hester et al. 2018, keeps its demonstrations for good). 0 = one ring for both, the
    paper's Table A1. Not in the paper: in S0 the expert's braking behind a slow leader
    happens in the first ~150 episodes, which a 38,400 ring has overwritten by episode 400."""

    def __post_init__(self) -> None:
        if self.weight_norm not in ("batch", "buffer"):
            raise ValueError(f"replay weight_norm must be 'batch' or 'buffer', got {self.weight_norm!r}")
        if not isinstance(self.capacity, int) or self.capacity < 1:
            raise ValueError(f"replay capacity must be a positive int, got {self.capacity!r}")
        if not isinstance(self.human_capacity, int) or self.human_capacity < 0:
            raise ValueError(f"replay human_capacity must be an int >= 0 (0 = one ring), got {self.human_capacity!r}")
        if self.alpha < 0:
            raise ValueError(f"replay alpha must be >= 0, got {self.alpha}")
        if self.beta < 0:
            raise ValueError(f"replay beta must be >= 0, got {self.beta}")
        if self.eps <= 0:
            raise ValueError(f"replay eps must be > 0 (it keeps priorities positive), got {self.eps}")


_SCALARS = {"reward": np.float32, "terminated": np.bool_, "truncated": np.bool_, "delta": np.bool_, "du_rl": np.float32,
            "du_h": np.float32}
_ACTIONS = ("action", "a_rl", "a_h")


class ReplayBuffer:
    """Ring buffer of transitions with an injected sampler (prioritized by default).

    ``pos`` / ``size`` are the main ring's; ``h_pos`` / ``h_size`` the human ring's
    (always 0 with ``human_capacity`` = 0). ``len(buffer)`` counts both."""

    def __init__(
        self,
        obs_shape: tuple[int, ...],
        act_dim: int,
        config: ReplayConfig = ReplayConfig(),
        obs_dtype: np.dtype | type = np.float32,
        sampler: Sampler | None = None,
    ) -> None:
        if act_dim < 1:
            raise ValueError(f"act_dim must be >= 1, got {act_dim}")
        self.obs_shape = tuple(int(d) for d in obs_shape)
        self.act_dim = int(act_dim)
        self.config = config
        cap = config.capacity + config.human_capacity  # slots in all
        self.sampler: Sampler = sampler if sampler is not None else (
            PrioritizedSampler(cap, config.alpha, config.beta, config.eps, config.weight_norm) if config.prioritized
            else UniformSampler()
        )
        self._data: dict[str, np.ndarray] = {
            "obs": np.zeros((cap, *self.obs_shape), dtype=obs_dtype),
            "next_obs": np.zeros((cap, *self.obs_shape), dtype=obs_dtype),
            **{k: np.zeros((cap, self.act_dim), dtype=np.float32) for k in _ACTIONS},
            **{k: np.zeros(cap, dtype=t) for k, t in _SCALARS.items()},
        }
        self.pos = 0  # next slot of the main ring to write
        self.size = 0  # valid slots of the main ring: [0, size)
        self.h_pos = 0  # next slot of the human ring, relative to its start (capacity)
        self.h_size = 0  # valid slots of the human ring: [capacity, capacity + h_size)
        self.n_added = 0  # total transitions ever added

    def __len__(self) -> int:
        return self.size + self.h_size

    @property
    def n_human(self) -> int:
        """Number of stored D2 (human) transitions."""
        return int(self._data["delta"][: self.size].sum()) + self.h_size

    def _ring_write(self, n: int, human: bool) -> np.ndarray:
        """Slots for ``n`` new rows of one ring (advancing it)."""
        if human:
            cap = self.config.human_capacity
            idx = self.config.capacity + (self.h_pos + np.arange(n)) % cap
            self.h_pos, self.h_size = int((self.h_pos + n) % cap), min(self.h_size + n, cap)
        else:
            cap = self.config.capacity
            idx = (self.pos + np.arange(n)) % cap
            self.pos, self.size = int((self.pos + n) % cap), min(self.size + n, cap)
        return idx.astype(np.int64)

    def _slots_of_rank(self, rank: np.ndarray) -> np.ndarray:
        """The rank-th valid slot (main ring first), for samplers that draw ranks."""
        return np.where(rank < self.size, rank, rank - self.size + self.config.capacity)

    def add(self, t: Transition) -> np.ndarray:
        """Store one transition or a batch (leading B axis). Returns the slots written, int64 [B]."""
        obs = np.asarray(t.obs)
        single = obs.shape == self.obs_shape
        fields = {k: np.asarray(v) for k, v in t._asdict().items()}
        if single:
            fields = {k: v[None] for k, v in fields.items()}
        b = fields["obs"].shape[0]
        for k in ("obs", "next_obs"):
            if fields[k].shape != (b, *self.obs_shape):
                raise ValueError(f"Transition.{k} has shape {fields[k].shape}, expected ({b}, *{self.obs_shape})")
        for k in _ACTIONS:
            if fields[k].shape != (b, self.act_dim):
                raise ValueError(f"Transition.{k} has shape {fields[k].shape}, expected ({b}, {self.act_dim})")
            if not np.all(np.isfinite(fields[k])):
                raise ValueError(f"Transition.{k} contains NaN/inf; store zeros for absent human actions")
        for k in _SCALARS:
            if fields[k].shape != (b,):
                raise ValueError(f"Transition.{k} has shape {fields[k].shape}, expected ({b},)")
        for k in ("reward", "du_rl", "du_h"):
            if not np.all(np.isfinite(fields[k])):
                raise ValueError(f"Transition.{k} contains NaN/inf")
        human = fields["delta"].astype(bool) if self.config.human_capacity > 0 else np.zeros(b, dtype=bool)
        n_h = int(human.sum())
        if b - n_h > self.config.capacity or n_h > self.config.human_capacity:
            raise ValueError(f"cannot add {b} transitions ({n_h} human) at once to a buffer of capacity "
                             f"{self.config.capacity} (+ {self.config.human_capacity} human slots)")
        idx = np.empty(b, dtype=np.int64)  # [B], in the order given
        idx[~human] = self._ring_write(b - n_h, human=False)
        if n_h:
            idx[human] = self._ring_write(n_h, human=True)
        for k, v in fields.items():
            self._data[k][idx] = v
        self.n_added += b
        self.sampler.on_add(idx)
        return idx

    def get(self, indices: np.ndarray) -> Transition:
        """The stored transitions at ``indices`` (int [B]) as a batched Transition (copies)."""
        idx = np.asarray(indices, dtype=np.int64)
        c = self.config.capacity
        if np.any(idx < 0) or np.any((idx >= self.size) & ((idx < c) | (idx >= c + self.h_size))):
            extra = f" or [{c}, {c + self.h_size})" if self.config.human_capacity else ""
            raise IndexError(f"replay index out of range [0, {self.size}){extra}")
        return Transition(**{k: self._data[k][idx] for k in Transition._fields})

    def sample(self, batch_size: int, rng: np.random.Generator) -> ReplayBatch:
        """Draw batch_size transitions (with replacement) via the sampler."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer; add transitions first")
        idx, w = self.sampler.sample(len(self), batch_size, rng)
        if self.sampler.draws_ranks:
            idx = self._slots_of_rank(idx)
        t = self.get(idx)
        return ReplayBatch(*t, indices=idx, weights=w.astype(np.float32))

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set k_i (Eq. (27)/(28), eps included) for sampled slots."""
        self.sampler.update(indices, priorities)

    def state_dict(self) -> dict:
        """Stored rows, ring position and sampler state (priorities), for checkpoints.

        Arrays are returned as torch tensors (copies), so the dict is safe for
        torch.save / torch.load(weights_only=True).
        """
        c = self.config.capacity
        return _tensors({
            "data": {k: v[: self.size].copy() for k, v in self._data.items()},
            "pos": self.pos,
            "size": self.size,
            "human_data": {k: v[c: c + self.h_size].copy() for k, v in self._data.items()},
            "h_pos": self.h_pos,
            "h_size": self.h_size,
            "n_added": self.n_added,
            "sampler": self.sampler.state_dict(),
        })

    def load_state_dict(self, state: dict) -> None:
        state = _arrays(state)
        size = int(state["size"])
        h_size = int(state.get("h_size", 0))  # checkpoints from before human_capacity have none
        if size > self.config.capacity:
            raise ValueError(f"checkpoint holds {size} transitions, "
                             f"more than this buffer's capacity {self.config.capacity}")
        if h_size > self.config.human_capacity:
            raise ValueError(f"checkpoint holds {h_size} human transitions in their own ring; this buffer has "
                             f"human_capacity {self.config.human_capacity}: "
                             "set --replay.human-capacity to at least that")
        c = self.config.capacity
        for part, start, n in (("data", 0, size), ("human_data", c, h_size)):
            for k, v in state.get(part, {}).items():
                if v.shape[1:] != self._data[k].shape[1:]:
                    raise ValueError(f"replay field {k} shape {v.shape[1:]} "
                                     f"does not match buffer {self._data[k].shape[1:]}")
                self._data[k][start: start + n] = v
        self.pos, self.size, self.n_added = int(state["pos"]), size, int(state["n_added"])
        self.h_pos, self.h_size = int(state.get("h_pos", 0)), h_size
        self.sampler.load_state_dict(state["sampler"])


def _tensors(x):
    """np.ndarray -> torch.Tensor, recursively through dicts."""
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(x))
    if isinstance(x, dict):
        return {k: _tensors(v) for k, v in x.items()}
    return x


def _arrays(x):
    """torch.Tensor -> np.ndarray, recursively through dicts (inverse of _tensors)."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    if isinstance(x, dict):
        return {k: _arrays(v) for k, v in x.items()}
    return x
