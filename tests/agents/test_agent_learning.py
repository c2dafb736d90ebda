"""Each agent family learns the toy point-mass task (agents_toy.py) and clearly beats random.

Random policy: about -6.6 per episode; the scripted expert: about -1.1. Each run is a
few thousand env steps with small nets (a few seconds on one core).
"""

import agents_toy as toy
import pytest

from hiril.agents import HiRILConfig, HULAConfig, IARLConfig, TD3Config, make_agent
from hiril.nets.critic import BIQNConfig

STEPS = 3000
_COMMON = dict(hidden=(64, 64), expl_decay_steps=STEPS // 2, batch_size=64, actor_lr=1e-3, critic_lr=1e-3,
               target_tau=0.01, seed=0)
_BIQN = dict(hidden=(64, 64), n_cos=32)
CASES = {
    # name: (config, gate mode, tau_risk)
    "td3": (TD3Config(**_COMMON), "none", 0.0),
    "iarl": (IARLConfig(**_COMMON), "operator", 0.0),
    "hiril": (HiRILConfig(**_COMMON, biqn=BIQNConfig(**_BIQN)), "risk", 0.2),
    "hula": (HULAConfig(**_COMMON, biqn=BIQNConfig(**_BIQN, bayesian_layers=0)), "risk", 0.2),
}


def test_toy_task_reference_returns():
    class Expert:
        def act(self, obs, explore):
            return toy.expert(obs)

    assert toy.random_return() < -5.5
    assert toy.evaluate(Expert()) > -1.5


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", list(CASES))
def test_agent_learns_point_mass_and_beats_random(name):
    cfg, mode, tau = CASES[name]
    agent = make_agent(name, toy.PointMass.obs_shape, toy.PointMass.act_dim, cfg)
    untrained = toy.evaluate(agent)
    out = toy.train(agent, STEPS, mode=mode, tau_risk=tau)
    trained = toy.evaluate(agent)
    rand = toy.random_return()
    assert trained > rand + 4.0, (name, trained, rand, untrained, out)
    assert trained > untrained + 1.0, (name, trained, untrained)
    if mode != "none":  # the gate actually handed control to the operator and those rows were stored as D2
        assert out["human_steps"] > 0 and out["n_human"] == out["human_steps"] and out["takeovers"] > 0
    else:
        assert out["human_steps"] == 0
