"""A run's policy for the console, in a child process that holds torch (review's intended paths,
practice's ``--practice-checkpoint``).

The console's own process never imports torch: its import costs seconds, and on a loaded machine so
does its exit, which would hold up the console's shutdown past its SIGTERM grace. :class:`TorchChild`
is one ``multiprocessing`` child (spawn), started on first use and terminated (not waited for) at
close; the functions below run in it, each checkpoint loaded once.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import threading
from typing import Any

import numpy as np

from hiril.transport.messages import obs_from_bytes

log = logging.getLogger(__name__)


class TorchChild:
    """``call(fn, *args)``: ``fn(*args)`` in the child (thread-safe; started on first use)."""

    def __init__(self) -> None:
        self._pool: Any = None
        self._lock = threading.Lock()

    def call(self, fn: Any, *args: Any) -> Any:
        with self._lock:
            if self._pool is None:
                self._pool = mp.get_context("spawn").Pool(1)
            pool = self._pool
        return pool.apply(fn, args)

    def close(self) -> None:
        with self._lock:
            if self._pool is not None:
                self._pool.terminate()
                self._pool = None


# -- in the child ------------------------------------------------------------------------------------
_LOADED: dict[str, Any] = {}


def _load(ckpt: str, obs_shape: tuple[int, ...] | None = None) -> tuple[Any, float | None, Any]:
    """(state or None, tau, agent or None) of checkpoint ``ckpt``, loaded once (a failure is logged, then None)."""
    if ckpt not in _LOADED:
        import torch

        from hiril.train.evaluate import checkpoint_tau

        try:
            state = torch.load(ckpt, weights_only=False)
            _LOADED[ckpt] = (state, checkpoint_tau(state), None)
        except Exception as exc:  # noqa: BLE001 - the caller goes on without a policy
            log.warning("%s: cannot load it: %s", ckpt, exc)
            _LOADED[ckpt] = (None, None, None)
    state, tau, agent = _LOADED[ckpt]
    if agent is None and state is not None and obs_shape is not None:
        from hiril.agents import agent_from_state

        agent = agent_from_state(state["agent"], obs_shape, 2)
        _LOADED[ckpt] = (state, tau, agent)
    return _LOADED[ckpt]


def tau_of(ckpt: str) -> float | None:
    """tau_risk as the checkpoint has it (hiril.train.evaluate.checkpoint_tau), None where it holds none."""
    return _load(ckpt)[1]


def plan(ckpt: str, road: dict[str, Any], layout: dict[str, Any], rows: list[tuple],
         opts: dict[str, int]) -> list[Any] | None:
    """The intention (hiril.gate.intention) of every logged step (episode, step, obs, obs_shape, a_rl, du_rl),
    as dicts or None per step; None when the checkpoint cannot be loaded."""
    from hiril.gate.intention import IntentionPlanner

    if not rows:
        return []
    agent = _load(ckpt, tuple(rows[0][3]))[2]
    if agent is None:
        return None
    planner = IntentionPlanner(agent, opts["steps"], opts["every"], opts["du_points"], compiled=opts["compiled"])
    out: list[Any] = []
    for episode, step, obs, shape, a_rl, du_rl in rows:
        it = planner.plan("review", episode, road, layout, obs_from_bytes(obs, shape),
                          np.asarray(a_rl, dtype=np.float32), du_rl)
        out.append(None if it is None else {**dataclasses.asdict(it), "step": step})
    if planner.refused:
        log.info("no intended paths for some steps: %s", next(iter(planner.refused.values())))
    return out


_SCORERS: dict[str, Any] = {}


def act(ckpt: str, obs: list[float]) -> tuple[list[float], float, float | None]:
    """(greedy pi(s), DU(s, pi(s)), tau) of the checkpoint's agent at observation ``obs`` (a flat kinematic
    one); DU 0 for agents without the NumPy critic mirror. ValueError when the checkpoint cannot be loaded."""
    from hiril.gate.intention import fast_du_scorer

    o = np.asarray(obs, dtype=np.float32)
    _, tau, agent = _load(ckpt, o.shape)
    if agent is None:
        raise ValueError(f"{ckpt}: cannot load the checkpoint (see the console's log)")
    fast = agent.fast_policy(1)
    if fast is None:
        raise ValueError(f"{ckpt}: its agent has no NumPy actor mirror (a flat observation's CPU policy)")
    if ckpt not in _SCORERS:
        _SCORERS[ckpt] = fast_du_scorer(agent, np.random.default_rng([0, 0x9AC]))
    a = fast.actor(o[None])[0]
    score = _SCORERS[ckpt]
    du = float(score(o[None], a[None].astype(np.float32))[0]) if score is not None else 0.0
    return [float(x) for x in np.clip(a, -1.0, 1.0)], du, tau
