"""One algorithm, two runtimes: the embedded trainer and the distributed stack decide the same.

Both run the library defaults (budget threshold, minimum hold, Eq. (25) shaping) on S0 with the
same seed, one simulator worker and one simulated expert station. While the weights are the same
version (no update yet: learning_starts is beyond the horizon), every step's decision must match:
who drives, the takeover lengths, a_RL, the executed action, DU(s, a_RL), the shaped reward.
Then, learning on, the human-driven fraction of both tracks the same budget. Real processes:
router, learner, gate, hiril.sim and hiril.operator on 127.0.0.1; the embedded side is
hiril.train's Trainer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from stack_helpers import decode_log, free_port, wait_until

from hiril.agents.options import LearnConfig
from hiril.gate.decision import TAKEOVER_REASONS
from hiril.gate.intervention import InterventionConfig, RiskThreshold
from hiril.router import start_router
from hiril.train.loop import TrainConfig, Trainer
from hiril.transport.codec import Decoder
from hiril.transport.keys import Keys
from hiril.transport.messages import TakeoverRequest, Transition
from hiril.transport.session import Node
from hiril.up import procs

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

SEED = 4
STEPS = 240  # > 2 episodes of S0, all before any update


def _embedded(run_dir: Path, steps: int, learning_starts: int, lookahead: int = 0) -> dict[str, np.ndarray]:
    tr = Trainer(TrainConfig(seed=SEED, episodes=50, max_steps=steps, eval_every=0, threads=1, progress=False,
                             learn=LearnConfig(learning_starts=learning_starts), run_dir=run_dir,
                             intervention=InterventionConfig(lookahead_steps=lookahead, lookahead_gain=float("inf"))))
    try:
        tr.run()
        n = len(tr.replay)
        d = {k: tr.replay._data[k][:n].copy() for k in ("delta", "reward", "a_rl", "action", "du_rl")}
        d["episode_ends"] = np.array([m.steps for m in tr.history])
        d["lookahead_steps"] = np.array([m.extra.get("lookahead_steps", 0) for m in tr.history])
        return d
    finally:
        tr.close()


def _distributed(tmp: Path, steps: int, learning_starts: int, inference: str = "gate",
                 lookahead: int = 0, requests: list[TakeoverRequest] | None = None) -> list[Transition]:
    """The first ``steps`` transitions the learner logged; the gate's TakeoverRequests meanwhile go
    into ``requests`` when given."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(endpoint, timeout_s=30)
    probe = Node.connect(endpoint, Keys("parity"), "station", "probe")  # no token: not a station the gate serves
    req_q = probe.subscribe(probe.keys.takeover_request, capacity=4096)
    common = ["--zenoh", endpoint, "--run", "parity", "--log-level", "WARNING"]
    started: list[procs.ServiceProcess] = []
    run_dir = tmp / "dist"

    def start(name: str, module: str, args: list[str]) -> None:
        started.append(procs.start(module, common + args, timeout_s=120, log_path=tmp / f"{name}.log"))

    try:
        start("learner", "hiril.learner", ["--seed", str(SEED), "--run-dir", str(run_dir),
                                           "--learning-starts", str(learning_starts), "--checkpoint-every-s", "3"])
        start("gate", "hiril.gate", ["--seed", str(SEED), "--max-wait-s", "10",  # no fallback: the station answers
                                     "--lookahead-steps", str(lookahead), "--lookahead-gain", "inf"])
        start("op-0", "hiril.operator", ["--station-id", "op-0", "--model", "expert", "--seed", str(SEED)])
        start("sim-0", "hiril.sim", ["--worker-id", "sim-0", "--scenario", "0", "--seed", str(SEED),
                                     "--inference", inference])
        log = run_dir / "transitions.log"
        wait_until(lambda: log.exists() and sum(isinstance(t, Transition) for t in decode_log(log)) >= steps,
                   300, f"{steps} transitions in the learner's log")
        if requests is not None:
            dec = Decoder(TakeoverRequest)
            requests += [m for m in (dec.decode(it.payload) for it in req_q.drain()) if isinstance(m, TakeoverRequest)]
    finally:
        for p in reversed(started):
            p.stop()
        probe.close()
        router.stop()
    rows = [t for t in decode_log(run_dir / "transitions.log") if isinstance(t, Transition)]
    return sorted(rows, key=lambda t: (t.episode, t.step))[:steps]


def _runs(delta: np.ndarray) -> list[int]:
    """Lengths of the takeovers (runs of Delta = 1)."""
    out, n = [], 0
    for d in list(delta) + [False]:
        if d:
            n += 1
        elif n:
            out.append(n)
            n = 0
    return out


def _handed_back(delta: np.ndarray, ends: list[bool]) -> list[int]:
    """Lengths of the takeovers that ended with a step back to the policy (not cut by the episode's end)."""
    out, n = [], 0
    for d, end in zip(delta, ends):
        if d:
            n += 1
        elif n:
            out.append(n)
            n = 0
        if end:
            n = 0
    return out


@pytest.mark.parametrize("inference, lookahead", [("gate", 0), ("local", 0), ("gate", 20), ("local", 20)])
def test_embedded_and_distributed_make_the_same_decisions_step_for_step(tmp_path: Path, inference: str,
                                                                        lookahead: int) -> None:
    """In both placements of a_RL and DU (hiril.sim --inference): the gate's batched call, or the
    worker's own with the gate's threshold state (hiril.sim.local); with and without the look-ahead
    takeover (--lookahead-steps, rolled by the embedded trainer, the gate or the local worker; with an
    infinite gain, so that every predicted collision is taken and the 240 steps hold some)."""
    emb = _embedded(tmp_path / "emb", STEPS, 10**6, lookahead)
    if lookahead:  # the look-ahead took steps from the policy, so the match below covers its decisions
        assert emb["lookahead_steps"].sum() > 0
    requests: list[TakeoverRequest] = []
    dist = _distributed(tmp_path, STEPS, 10**6, inference, lookahead, requests)
    assert len(dist) == STEPS and len(emb["delta"]) == STEPS
    assert all(t.weight_version == 0 for t in dist)
    assert [t.source for t in dist].count("fallback") == 0
    d_delta = np.array([t.delta for t in dist], dtype=bool)
    first = int(np.argmax(d_delta != emb["delta"])) if np.any(d_delta != emb["delta"]) else STEPS
    assert first == STEPS, f"who drives differs first at step {first}"
    assert 0 < d_delta.sum() < STEPS, "the budget threshold hands some steps, not all or none, to the expert"
    assert _runs(d_delta) == _runs(emb["delta"])
    # Each takeover's request says why (what the console tells the person): the look-ahead's own
    # takeovers say "lookahead" (DU under tau); without the look-ahead every one is DU over tau.
    reasons = {q.reason for q in requests}
    assert requests and reasons <= set(TAKEOVER_REASONS) - {"monitor"}
    assert ("lookahead" in reasons) == bool(lookahead), reasons
    handed_back = _handed_back(d_delta, [bool(t.terminated or t.truncated) for t in dist])
    assert handed_back and min(handed_back) >= InterventionConfig().min_hold_steps  # the minimum hold, in both
    # Eq. (25); the replay keeps rewards in float32
    np.testing.assert_allclose([t.reward_shaped for t in dist], emb["reward"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose([t.action_rl for t in dist], emb["a_rl"], atol=1e-6)
    np.testing.assert_allclose([t.action for t in dist], emb["action"], atol=1e-6)
    np.testing.assert_allclose([t.du_rl for t in dist], emb["du_rl"], rtol=1e-5, atol=1e-9)
    ends = np.cumsum(emb["episode_ends"])
    ended = [i + 1 for i, t in enumerate(dist) if t.terminated or t.truncated]
    assert ended == list(ends[ends < STEPS])  # the embedded run's last episode is cut by max_steps
    # The steps the look-ahead alone took, per episode: hiril.train's episodes.jsonl count and the flags of the
    # transitions the learner counts into its own (hiril.learner.state; None where the look-ahead is off).
    if lookahead:
        starts = [0, *ended[:-1]]
        per_episode = [sum(bool(t.lookahead) for t in dist[a:b]) for a, b in zip(starts, ended)]
        assert per_episode == list(emb["lookahead_steps"][:len(ended)]) and sum(per_episode) > 0
    else:
        assert all(t.lookahead is None for t in dist)


def test_the_human_driven_fraction_tracks_the_same_budget_in_both(tmp_path: Path) -> None:
    steps = 1500
    emb = _embedded(tmp_path / "emb", steps, 256)
    dist = _distributed(tmp_path, steps, 256)
    th = RiskThreshold(InterventionConfig())
    budget = []
    for _ in range(steps):
        budget.append(th.budget())
        th.steps += 1
    target = float(np.mean(budget))  # ~0.78: the schedule's mean over these steps
    h_emb = float(np.mean(emb["delta"]))
    h_dist = float(np.mean([t.source != "rl" for t in dist]))  # the budget spends fallback steps too
    assert abs(h_emb - target) < 0.1, f"embedded human fraction {h_emb:.3f}, budget {target:.3f}"
    assert abs(h_dist - target) < 0.1, f"distributed human fraction {h_dist:.3f}, budget {target:.3f}"
    assert max(t.weight_version for t in dist) > 0, "the learner published new weights meanwhile"
