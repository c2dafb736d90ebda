"""The risk gate (paper §5.1): who drives, per algorithm, batched over workers."""

from __future__ import annotations

import numpy as np
import pytest

from hiril.agents import make_agent
from hiril.gate.decision import Gate
from hiril.gate.intervention import InterventionConfig

OBS = (6,)


def fixed(tau: float, **kw) -> InterventionConfig:
    """The constant Eq. (23) threshold (the library default adapts tau to a budget)."""
    return InterventionConfig(threshold="fixed", tau_risk=tau, **kw)


def _obs(b: int) -> np.ndarray:
    return np.random.default_rng(0).standard_normal((b, *OBS)).astype(np.float32)


def test_hiril_hands_over_exactly_where_du_exceeds_tau() -> None:
    agent = make_agent("hiril", OBS, 2)
    obs = _obs(64)
    low = Gate(agent, fixed(0.0), has_operator=True).propose(obs, explore=False)
    assert np.all(low.du_rl > 0) and low.delta.all()  # DU > 0 everywhere: all hand over
    high = Gate(agent, fixed(1e9), has_operator=True).propose(obs, explore=False)
    assert not high.delta.any()
    tau = float(np.median(high.du_rl))
    d = Gate(agent, fixed(tau), has_operator=True).propose(obs, explore=False)
    assert np.array_equal(d.delta, d.du_rl > tau)  # Eq. (23), row by row, on the risk it scored


def test_no_operator_means_no_takeover_whatever_the_risk() -> None:
    agent = make_agent("hiril", OBS, 2)
    d = Gate(agent, fixed(-1e9 + 1), has_operator=False).propose(_obs(8), explore=False)
    assert not d.delta.any()


def test_iarl_follows_the_operators_judgement() -> None:
    agent = make_agent("iarl", OBS, 2)
    gate = Gate(agent, InterventionConfig(), has_operator=True)
    d = gate.propose(_obs(4), explore=False, wants_control=lambda i: i % 2 == 1)
    assert d.delta.tolist() == [False, True, False, True]
    with pytest.raises(ValueError, match="judgement"):
        gate.propose(_obs(4), explore=False)


def test_td3_never_asks_for_help() -> None:
    d = Gate(make_agent("td3", OBS, 2), fixed(0.0), has_operator=True).propose(_obs(8), False)
    assert not d.delta.any() and np.all(d.du_rl == 0)


def test_holding_rows_stay_with_the_operator() -> None:
    agent = make_agent("hiril", OBS, 2)
    d = Gate(agent, fixed(1e9), has_operator=True).propose(
        _obs(3), explore=False, holding=np.array([False, True, False]))
    assert d.delta.tolist() == [False, True, False]


def test_human_action_is_scored_for_the_risk_difference() -> None:
    agent = make_agent("hiril", OBS, 2)
    gate = Gate(agent, InterventionConfig(), has_operator=True)
    du_h = gate.score_human(_obs(5), np.zeros((5, 2), np.float32))
    assert du_h.shape == (5,) and np.all(du_h >= 0) and np.any(du_h > 0)
    assert np.all(Gate(make_agent("hula", OBS, 2), InterventionConfig(), True).score_human(
        _obs(5), np.zeros((5, 2), np.float32)) == 0)


def test_settle_executes_labels_and_counts_each_source_for_the_budget() -> None:
    agent = make_agent("hiril", OBS, 2)
    gate = Gate(agent, InterventionConfig(tau_risk=1.0, budget_start=0.5, budget_end=0.5), has_operator=True)
    obs = _obs(1)
    d = gate.propose(obs, explore=False)
    a_h = np.array([0.5, -0.25], dtype=np.float32)
    tau0 = gate.tau_risk
    rl = gate.settle(obs[0], d.a_rl[0], float(d.du_rl[0]), "rl")
    np.testing.assert_array_equal(rl.action, d.a_rl[0])  # Eq. (22) with Delta = 0
    assert not rl.delta and rl.du_h == 0.0 and not rl.a_h.any()
    assert gate.tau_risk < tau0  # an RL step under a 50% budget: tau falls (more help next time)
    human = gate.settle(obs[0], d.a_rl[0], float(d.du_rl[0]), "human", a_h)
    np.testing.assert_array_equal(human.action, a_h)  # Eq. (22) with Delta = I
    assert human.delta and human.du_h > 0 and human.source == "human"
    tau1 = gate.tau_risk
    fallback = gate.settle(obs[0], d.a_rl[0], float(d.du_rl[0]), "fallback", np.array([0.0, -1.0]))
    assert not fallback.delta and fallback.action.tolist() == [0.0, -1.0]  # driven, but no demonstration
    assert gate.tau_risk > tau1 and gate.threshold.steps == 3  # the budget spends the fallback's step too
    assert gate.settle(obs[0], d.a_rl[0], -0.5, "rl").du_rl == 0.0  # stored DU is a non-negative score
    with pytest.raises(ValueError, match="needs the action"):
        gate.settle(obs[0], d.a_rl[0], 0.1, "human")
    with pytest.raises(ValueError, match="source must be one of"):
        gate.settle(obs[0], d.a_rl[0], 0.1, "robot")


def test_random_takeover_score_ignores_du_but_keeps_it_and_spends_the_same_budget() -> None:
    agent = make_agent("hiril", OBS, 2)
    obs = _obs(4000)
    du = Gate(agent, fixed(0.5), has_operator=True).propose(obs, explore=False)
    rnd_gate = Gate(agent, fixed(0.5, takeover_score="random"), has_operator=True, seed=3)
    rnd = rnd_gate.propose(obs, explore=False)
    # DU is still scored (Eq. 28, metrics; a fresh Bayesian sample per call) and < 0.5 everywhere, so
    assert np.all(rnd.du_rl > 0) and rnd.du_rl.max() < 0.5 and du.du_rl.max() < 0.5
    assert not du.delta.any()  # Eq. (23) on DU never hands over,
    assert 0.45 < rnd.delta.mean() < 0.55  # while u ~ U(0, 1) > 0.5 does for half the rows, at random
    again = Gate(agent, fixed(0.5, takeover_score="random"), has_operator=True, seed=3).propose(obs, explore=False)
    assert np.array_equal(again.delta, rnd.delta)  # the control's draws are seeded
    # The budget rule settles the random score's share at the budget, as it does DU's.
    budget = InterventionConfig(takeover_score="random", budget_start=0.3, budget_end=0.3, threshold_lr=0.05)
    gate = Gate(agent, budget, has_operator=True, seed=0)
    share = []
    for _ in range(3000):
        d = gate.propose(obs[:1], explore=False)
        gate.observe(d.delta)
        share.append(bool(d.delta[0]))
    assert abs(np.mean(share[1000:]) - 0.3) < 0.05
    assert 0.6 < gate.tau_risk < 0.8  # the (1 - budget) quantile of U(0, 1)


def test_random_takeover_score_is_refused_where_no_risk_score_decides() -> None:
    with pytest.raises(ValueError, match="--algo iarl has no option --takeover-score"):
        Gate(make_agent("iarl", OBS, 2), InterventionConfig(takeover_score="random"), has_operator=True)
    with pytest.raises(ValueError, match="takeover_score"):
        InterventionConfig(takeover_score="dus")


def test_a_gate_given_lookahead_auto_looks_ahead_for_hiril_with_an_operator_only() -> None:
    """A Gate given --lookahead-steps auto itself (the entry points hand it a number) makes it the
    number the entry points would: on for hiril with an operator, off for hula and without one."""
    auto = InterventionConfig(lookahead_steps="auto")
    gate = Gate(make_agent("hiril", OBS, 2), auto, has_operator=True)
    assert gate.lookahead is not None and gate.config.lookahead_steps == 20
    assert Gate(make_agent("hula", OBS, 2), auto, has_operator=True).lookahead is None
    alone = Gate(make_agent("hiril", OBS, 2), auto, has_operator=False)
    assert alone.lookahead is None and alone.config.lookahead_steps == 0
    assert Gate(make_agent("hiril", OBS, 2), InterventionConfig(), has_operator=True).lookahead is None  # default
