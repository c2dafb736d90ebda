"""A tiny continuous control task for the agents' learning tests (pure numpy, vectorised).

1-D point mass: obs = [position p, goal g] in [-1, 1]^2, action a in [-1, 1] moves
p <- p + STEP * a. Reward -|p - g| per step; leaving |p| > 1.2 terminates with
-2 (a "crash"); 12 steps then truncation. The expert drives straight to the goal.
"""

from __future__ import annotations

import numpy as np

from hiril.gate.intervention import EpisodeInterventions, InterventionConfig, blend, decide
from hiril.replay import ReplayBuffer, ReplayConfig, Transition

STEP = 0.25
HORIZON = 12
LIMIT = 1.2
CRASH = -2.0


def fixed(tau: float, **kw) -> InterventionConfig:
    """The constant Eq. (23) threshold (the library default adapts tau to a budget)."""
    return InterventionConfig(threshold="fixed", tau_risk=tau, **kw)


class PointMass:
    """n parallel point masses; ``step`` auto-resets finished ones."""

    obs_shape = (2,)
    act_dim = 1

    def __init__(self, n: int, seed: int) -> None:
        self.n = n
        self.rng = np.random.default_rng(seed)
        self.p = np.zeros(n)
        self.g = np.zeros(n)
        self.t = np.zeros(n, dtype=np.int64)
        self._reset(np.ones(n, bool))

    def _reset(self, mask: np.ndarray) -> None:
        k = int(mask.sum())
        self.p[mask] = self.rng.uniform(-1, 1, k)
        self.g[mask] = self.rng.uniform(-1, 1, k)
        self.t[mask] = 0

    def obs(self) -> np.ndarray:
        return np.stack([self.p, self.g], axis=1).astype(np.float32)  # [n, 2]

    def step(self, a: np.ndarray):
        """a [n, 1] -> (next_obs [n, 2] before reset, reward [n], terminated [n], truncated [n])."""
        self.p = self.p + STEP * np.clip(a[:, 0], -1, 1)
        self.t += 1
        terminated = np.abs(self.p) > LIMIT
        reward = np.where(terminated, CRASH, -np.abs(self.p - self.g))
        truncated = ~terminated & (self.t >= HORIZON)
        next_obs = self.obs()
        self._reset(terminated | truncated)
        return next_obs, reward, terminated, truncated


def expert(obs: np.ndarray) -> np.ndarray:
    """The scripted operator: full speed towards the goal, exact stop on it. [n, 2] -> [n, 1]."""
    return np.clip((obs[:, 1] - obs[:, 0]) / STEP, -1, 1)[:, None].astype(np.float32)


def operator_judgement(obs: np.ndarray, a_rl: np.ndarray) -> np.ndarray:
    """IARL's operator: takes over when the RL action heads away from the goal while far from it."""
    err = obs[:, 1] - obs[:, 0]
    return (np.abs(err) > 0.5) & (np.sign(a_rl[:, 0]) != np.sign(err))


def evaluate(agent, episodes: int = 64, seed: int = 999) -> float:
    """Mean greedy return over ``episodes`` episodes (no human)."""
    env = PointMass(episodes, seed)
    ret = np.zeros(episodes)
    alive = np.ones(episodes, bool)
    for _ in range(HORIZON):
        _, r, term, trunc = env.step(agent.act(env.obs(), explore=False))
        ret += np.where(alive, r, 0.0)
        alive &= ~(term | trunc)
    return float(ret.mean())


def random_return(episodes: int = 256, seed: int = 999) -> float:
    """Mean return of the uniform random policy."""
    rng = np.random.default_rng(seed)
    env = PointMass(episodes, seed)
    ret = np.zeros(episodes)
    alive = np.ones(episodes, bool)
    for _ in range(HORIZON):
        _, r, term, trunc = env.step(rng.uniform(-1, 1, (episodes, 1)))
        ret += np.where(alive, r, 0.0)
        alive &= ~(term | trunc)
    return float(ret.mean())


def train(agent, steps: int, n_envs: int = 8, mode: str = "none", tau_risk: float = 0.0,
          r_p: float = -0.5, updates_per_step: int = 2, warmup: int = 256, seed: int = 0) -> dict:
    """Embedded loop over the toy: act, gate (Eq. 22-23 via hiril.gate.intervention), shape (Eq. 25), store, update.

    mode: "none" (no human), "risk" (takeover when agent.risk > tau_risk), "operator" (IARL).
    Returns counters: human steps, takeovers, transitions.
    """
    env = PointMass(n_envs, seed)
    buf = ReplayBuffer(env.obs_shape, env.act_dim, ReplayConfig(capacity=20_000))
    books = [EpisodeInterventions(fixed(tau_risk, r_p=r_p)) for _ in range(n_envs)]
    human_steps = takeovers = 0
    obs = env.obs()
    for _ in range(steps // n_envs):
        a_rl = agent.act(obs, explore=True)
        a_h = expert(obs)
        risk = agent.risk(obs, a_rl) if mode == "risk" else None
        flag = operator_judgement(obs, a_rl) if mode == "operator" else np.zeros(n_envs, bool)
        delta = decide(risk, tau_risk, flag)  # Eq. (23), or the operator's judgement (IARL)
        du_h = agent.risk(obs, a_h) if mode == "risk" and delta.any() else np.zeros(n_envs)
        a = blend(a_rl, a_h, delta)
        next_obs, r, term, trunc = env.step(a)
        shaped = np.empty(n_envs)
        for i, book in enumerate(books):
            rec = book.record(bool(delta[i]), float(r[i]))
            shaped[i] = rec.reward_shaped
            takeovers += int(rec.onset)
            if term[i] or trunc[i]:
                book.reset()
        human_steps += int(delta.sum())
        buf.add(Transition(obs, a, shaped, next_obs, term, trunc, delta, a_rl,
                           np.where(delta[:, None], a_h, 0.0), risk if risk is not None else np.zeros(n_envs),
                           np.where(delta, du_h, 0.0)))
        obs = env.obs()
        if len(buf) >= warmup:
            for _ in range(updates_per_step):
                agent.update(buf)
    return {"human_steps": human_steps, "takeovers": takeovers, "transitions": buf.n_added, "n_human": buf.n_human}
