"""Eq. (22)-(23) gate, Eq. (25) onset shaping and per-episode bookkeeping."""

import dataclasses

import numpy as np
import pytest

from hiril.gate.intervention import (
    EpisodeInterventions,
    InterventionConfig,
    blend,
    decide,
    onset,
    shaped_reward,
    takeover,
)


def test_takeover_is_strictly_above_threshold_eq23():
    np.testing.assert_array_equal(takeover(np.array([0.5, 1.0, 1.0001, 7.0]), 1.0), [False, False, True, True])
    with pytest.raises(ValueError, match="NaN"):
        takeover(np.array([np.nan]), 1.0)


def test_blend_picks_the_human_action_for_the_whole_vector_eq22():
    a_rl = np.array([[0.1, 0.2], [0.3, 0.4]])
    a_h = np.array([[-1.0, -0.5], [0.9, 0.8]])
    np.testing.assert_allclose(blend(a_rl, a_h, np.array([False, True])), [[0.1, 0.2], [0.9, 0.8]])
    with pytest.raises(ValueError, match="blend needs"):
        blend(a_rl, a_h[:1], np.array([False, True]))


def test_onset_and_shaped_reward_eq25():
    d = np.array([True, True, False, True])
    d_prev = np.array([False, True, True, True])
    np.testing.assert_array_equal(onset(d, d_prev), [True, False, False, False])
    np.testing.assert_allclose(shaped_reward(np.array([1.0, 1.0, 1.0, 1.0]), d, d_prev, -5.0), [-4.0, 1, 1, 1])


def test_shaping_applied_once_per_takeover_and_excluded_from_reported_reward():
    ep = EpisodeInterventions(InterventionConfig(r_p=-2.0))
    deltas = [True, True, False, False, True, True, True, False]  # two takeovers, first one at t = 0
    out = [ep.record(d, 1.0) for d in deltas]
    assert [o.onset for o in out] == [True, False, False, False, True, False, False, False]
    assert [o.reward_shaped for o in out] == [-1.0, 1, 1, 1, -1.0, 1, 1, 1]
    assert [o.shaping for o in out] == [-2.0, 0, 0, 0, -2.0, 0, 0, 0]
    assert ep.takeovers == 2 and ep.human_steps == 5 and ep.steps == 8
    assert ep.reward == 8.0  # reported reward: env reward only
    assert ep.reward_shaped == 4.0 and ep.shaping == -4.0
    assert ep.step_rate == 5 / 8 and ep.intervened
    s = ep.summary()
    assert s["rollout/reward"] == 8.0 and s["human/takeovers"] == 2.0


def test_reset_clears_previous_delta_so_a_new_episode_can_start_with_an_onset():
    ep = EpisodeInterventions(InterventionConfig(r_p=-1.0))
    ep.record(True, 0.0)
    ep.reset()
    assert ep.steps == 0 and not ep.intervened and ep.step_rate == 0.0
    assert ep.record(True, 0.0).onset


def test_no_shaping_ablation_counts_onsets_but_adds_nothing():
    ep = EpisodeInterventions(InterventionConfig(r_p=-3.0, shaping=False))
    recs = [ep.record(d, 0.5) for d in (False, True, True)]
    assert [r.reward_shaped for r in recs] == [0.5, 0.5, 0.5]
    assert ep.takeovers == 1 and ep.shaping == 0.0


def test_config_and_reward_validation():
    with pytest.raises(ValueError, match="must be <= 0"):
        InterventionConfig(r_p=1.0)
    with pytest.raises(ValueError, match="tau_risk must be finite"):
        InterventionConfig(threshold="fixed", tau_risk=float("nan"))
    with pytest.raises(ValueError, match="reward must be finite"):
        EpisodeInterventions().record(False, float("inf"))


def test_decide_uses_risk_when_the_agent_has_one_else_the_operator_flag():
    flag = np.array([True, False])
    np.testing.assert_array_equal(decide(np.array([0.1, 5.0]), 1.0, flag), [False, True])  # risk wins over flag
    np.testing.assert_array_equal(decide(None, 1.0, flag), [True, False])  # IARL: operator's judgement
    with pytest.raises(ValueError, match="operator's takeover flag"):
        decide(None, 1.0)


def test_min_hold_keeps_a_takeover_for_its_first_steps_then_hands_back() -> None:
    ep = EpisodeInterventions(InterventionConfig(min_hold_steps=3))
    assert not ep.holding
    ep.record(True, 0.0)  # onset
    assert ep.holding
    ep.record(True, 0.0)
    assert ep.holding
    ep.record(True, 0.0)  # third human step: the hold is served
    assert not ep.holding
    ep.record(False, 0.0)
    assert not ep.holding and ep.takeovers == 1


def test_min_hold_one_is_the_papers_per_step_rule() -> None:
    ep = EpisodeInterventions(InterventionConfig(min_hold_steps=1))
    ep.record(True, 0.0)
    assert not ep.holding


def test_min_hold_must_be_a_positive_int() -> None:
    with pytest.raises(ValueError, match="min_hold_steps"):
        InterventionConfig(min_hold_steps=0)


# ---------------------------------------------------------------- the "budget" threshold
from hiril.gate.intervention import RiskThreshold  # noqa: E402


def test_fixed_threshold_never_moves():
    th = RiskThreshold(InterventionConfig(threshold="fixed", tau_risk=0.3))
    th.observe(np.ones(500, dtype=bool))
    assert th.tau == 0.3 and th.steps == 500


def test_budget_schedule_is_linear_then_constant():
    th = RiskThreshold(InterventionConfig(tau_risk=1.0, threshold="budget", budget_start=0.5, budget_end=0.1,
                                          budget_decay_steps=100))
    assert th.budget() == pytest.approx(0.5)
    th.observe(np.zeros(50, dtype=bool))
    assert th.budget() == pytest.approx(0.3)
    th.observe(np.zeros(100, dtype=bool))
    assert th.budget() == pytest.approx(0.1)


@pytest.mark.parametrize("rho", [0.05, 0.2, 0.5])
def test_budget_threshold_tracks_the_budget_and_finds_the_du_quantile(rho):
    """Eq. (23) with tau from the budget rule: the human-step rate converges to rho and tau to
    the (1 - rho) quantile of the DU stream, from a start 1000x off."""
    rng = np.random.default_rng(0)
    th = RiskThreshold(InterventionConfig(tau_risk=100.0, threshold="budget", budget_start=rho, budget_end=rho,
                                          threshold_lr=0.02))
    human = []
    for _ in range(40_000):
        du = rng.lognormal(mean=-3.0, sigma=1.0)  # DU spans decades, like the critic's
        d = takeover(np.array([du]), th.tau)
        th.observe(d)
        human.append(bool(d[0]))
    rate = np.mean(human[-20_000:])
    assert rate == pytest.approx(rho, abs=0.02)
    q = np.quantile(rng.lognormal(-3.0, 1.0, 200_000), 1 - rho)
    assert th.tau == pytest.approx(q, rel=0.25)


def test_budget_threshold_state_round_trip():
    cfg = InterventionConfig(tau_risk=1.0, threshold="budget")
    a, b = RiskThreshold(cfg), RiskThreshold(cfg)
    a.observe(np.array([True, True, False]))
    b.load_state_dict(a.state_dict())
    assert (b.tau, b.steps, b.budget()) == (a.tau, a.steps, a.budget())


@pytest.mark.parametrize("kw, match", [
    ({"threshold": "quantile"}, "threshold must be"),
    ({"threshold": "budget", "tau_risk": 0.0}, "tau_risk must be > 0"),
    ({"threshold": "budget", "budget_start": 1.5}, "budget_start"),
    ({"threshold": "budget", "budget_end": -0.1}, "budget_end"),
    ({"threshold": "budget", "threshold_lr": 0.0}, "threshold_lr"),
    ({"threshold": "budget", "budget_decay_steps": -1}, "budget_decay_steps"),
])
def test_budget_threshold_bad_config_says_what_to_fix(kw, match):
    with pytest.raises(ValueError, match=match):
        InterventionConfig(**kw)


def test_options_an_algorithm_or_observation_cannot_use_are_refused_naming_them() -> None:
    from hiril.gate.intervention import check_for_algo

    for algo in ("td3", "iarl"):
        with pytest.raises(ValueError, match=f"--algo {algo} has no option --lookahead-steps"):
            check_for_algo(InterventionConfig(lookahead_steps=20), algo)
        with pytest.raises(ValueError, match=f"--algo {algo} has no option --takeover-score"):
            check_for_algo(InterventionConfig(takeover_score="random"), algo)
    with pytest.raises(ValueError, match="kinematic observations only"):
        check_for_algo(InterventionConfig(lookahead_steps=20), "hiril", "bev")
    with pytest.raises(ValueError, match="'c3' is a city route"):  # its signals and junctions cannot be rolled
        check_for_algo(InterventionConfig(lookahead_steps=20), "hiril", "kinematic", "c3")
    check_for_algo(InterventionConfig(lookahead_steps=20), "hiril", "kinematic", "s3")
    check_for_algo(InterventionConfig(), "hiril", "kinematic", "c3")
    from hiril.train.loop import TrainConfig
    from hiril.up.stack import UpConfig

    for make in (TrainConfig, UpConfig):  # both runtimes refuse it at start-up, before anything runs
        with pytest.raises(ValueError, match="'c3' is a city route"):
            make(scenario="c3", intervention=InterventionConfig(lookahead_steps=20))
    for algo in ("hiril", "hula"):
        check_for_algo(InterventionConfig(lookahead_steps=20, takeover_score="random"), algo)
    check_for_algo(InterventionConfig(), "td3", "bev")  # the defaults ask nothing of anyone


def test_lookahead_auto_is_on_for_hiril_on_roads_and_off_elsewhere_saying_why() -> None:
    """--lookahead-steps auto: on (20 steps) for hiril with the DU score on a road spec's kinematic
    observation with an operator; off, with the reason in the line the entry points log, for the
    baselines, the random-takeover control, no operator, bev and the city routes (where an explicit
    --lookahead-steps N is refused instead). A number given is kept, in both runtimes' configs; the
    default is 0 (off)."""
    from hiril.gate.config import GateConfig
    from hiril.gate.intervention import AUTO_LOOKAHEAD_STEPS, check_for_algo, resolve_lookahead
    from hiril.train.loop import TrainConfig
    from hiril.up.stack import UpConfig, child_args

    assert InterventionConfig().lookahead_steps == 0
    auto = InterventionConfig(lookahead_steps="auto")
    on, why = resolve_lookahead(auto, "hiril", "kinematic", "s3")
    assert on.lookahead_steps == AUTO_LOOKAHEAD_STEPS == 20 and "--lookahead-steps 0" in why
    assert dataclasses.replace(on, lookahead_steps="auto") == auto  # nothing else moved
    off = {("hula", "kinematic", "0", "du", True): "--algo hula",
           ("iarl", "kinematic", "0", "du", True): "--algo iarl",
           ("td3", "kinematic", "0", "du", True): "--algo td3",
           ("hiril", "bev", "0", "du", True): "--obs bev",
           ("hiril", "kinematic", "c3", "du", True): "'c3' is a city route",
           ("hiril", "kinematic", "0", "random", True): "--takeover-score random",
           ("hiril", "kinematic", "0", "du", False): "no operator"}
    for (algo, obs, scenario, score, op), reason in off.items():
        cfg = InterventionConfig(takeover_score=score, lookahead_steps="auto")
        if score == "du":
            check_for_algo(cfg, algo, obs, scenario)  # "auto" is never refused: it turns itself off
        got, why = resolve_lookahead(cfg, algo, obs, scenario, has_operator=op)
        assert got.lookahead_steps == 0 and reason in why and "off" in why, (algo, obs, scenario, why)
    for n in (0, 7):
        given = InterventionConfig(lookahead_steps=n)
        assert resolve_lookahead(given, "hula", "kinematic", "0")[0].lookahead_steps == n
    # the entry points hold the number: config.json records it, hiril.up hands it to the gate
    train = TrainConfig(intervention=auto)
    assert train.intervention.lookahead_steps == 20 and "20 steps" in train.lookahead_note
    assert "off" in TrainConfig().lookahead_note and TrainConfig().intervention.lookahead_steps == 0
    for kw in ({"scenario": "c3"}, {"obs": "bev"}, {"algo": "hula"}, {"operator": "none"}):
        assert TrainConfig(intervention=auto, **kw).intervention.lookahead_steps == 0, kw
    assert UpConfig(scenario="c3", intervention=auto).intervention.lookahead_steps == 0
    assert GateConfig(zenoh="tcp/127.0.0.1:7447", intervention=auto).intervention.lookahead_steps == 20
    gate_args = dict(child_args(UpConfig(intervention=auto)))["hiril.gate"]
    assert gate_args[gate_args.index("--lookahead-steps") + 1] == "20"
    assert "--lookahead-steps" not in dict(child_args(UpConfig()))["hiril.gate"]  # the default: nothing to say
    with pytest.raises(ValueError, match="'auto' or an int"):
        InterventionConfig(lookahead_steps="sometimes")
