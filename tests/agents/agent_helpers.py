"""Small-network configs and a filled replay buffer for the agent tests."""

from __future__ import annotations

import numpy as np

from hiril.agents import HiRILConfig, HULAConfig, IARLConfig, TD3Config
from hiril.nets.critic import BIQNConfig
from hiril.replay import ReplayBuffer, ReplayConfig, Transition

OBS_DIM, ACT_DIM = 4, 2
_COMMON = dict(hidden=(32, 32), batch_size=16, expl_decay_steps=100)
_BIQN = dict(hidden=(32, 32), n_cos=16, k_tau=4, k_theta=4)


def small_config(name: str, seed: int = 0, **kw):
    if name == "hiril":
        return HiRILConfig(**_COMMON, seed=seed, biqn=BIQNConfig(**_BIQN), **kw)
    if name == "hula":
        return HULAConfig(**_COMMON, seed=seed, biqn=BIQNConfig(**_BIQN, bayesian_layers=0), risk_k_tau=8, **kw)
    if name == "iarl":
        return IARLConfig(**_COMMON, seed=seed, **kw)
    return TD3Config(**_COMMON, seed=seed, **kw)


def random_transitions(n: int, seed: int = 0, human_frac: float = 0.25) -> Transition:
    rng = np.random.default_rng(seed)
    delta = rng.random(n) < human_frac
    return Transition(
        obs=rng.standard_normal((n, OBS_DIM)).astype(np.float32),
        action=rng.uniform(-1, 1, (n, ACT_DIM)),
        reward=rng.standard_normal(n),
        next_obs=rng.standard_normal((n, OBS_DIM)).astype(np.float32),
        terminated=rng.random(n) < 0.1,
        truncated=rng.random(n) < 0.1,
        delta=delta,
        a_rl=rng.uniform(-1, 1, (n, ACT_DIM)),
        a_h=np.where(delta[:, None], rng.uniform(-1, 1, (n, ACT_DIM)), 0.0),
        du_rl=rng.random(n),
        du_h=np.where(delta, rng.random(n) * 0.5, 0.0),
    )


def filled_replay(n: int = 200, seed: int = 0, **kw) -> ReplayBuffer:
    buf = ReplayBuffer((OBS_DIM,), ACT_DIM, ReplayConfig(capacity=512))
    buf.add(random_transitions(n, seed, **kw))
    return buf
