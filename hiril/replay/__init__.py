"""Prioritized replay (sum-tree PER) with the TDRD priorities of Eq. (27)-(28)."""

from hiril.replay.buffer import ReplayBatch, ReplayBuffer, ReplayConfig, Transition
from hiril.replay.priorities import importance_weights, sampling_probabilities, td_priority, tdrd_priority
from hiril.replay.sampler import PrioritizedSampler, Sampler, UniformSampler
from hiril.replay.sumtree import SumTree

__all__ = [
    "ReplayBatch", "ReplayBuffer", "ReplayConfig", "Transition",
    "importance_weights", "sampling_probabilities", "td_priority", "tdrd_priority",
    "PrioritizedSampler", "Sampler", "UniformSampler", "SumTree",
]
