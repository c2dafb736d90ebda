"""Hand-checked D1/D2 split of Eq. (29) and Eq. (32), TD3 targets, the Eq. (21) schedule."""

import numpy as np
import pytest
import torch
from agent_helpers import ACT_DIM, OBS_DIM, small_config

from hiril.agents import make_agent
from hiril.agents.objectives import exploration_std, pool_batch, pool_d1_d2, smoothed_target_action, twin_q_target
from hiril.nets.losses import biqn_td_target, quantile_huber_loss


def test_pool_d1_d2_eq29_means_each_set_on_its_own():
    loss = torch.tensor([1.0, 2.0, 3.0, 4.0])
    human = torch.tensor([False, False, True, False])
    w = torch.tensor([1.0, 0.5, 1.0, 1.0])
    # D1 = rows 0, 1, 3: (1 + 0.5 * 2 + 4) / 3 = 2; D2 = row 2: 3.
    assert float(pool_d1_d2(loss, human, w)) == pytest.approx(5.0)
    assert float(pool_batch(loss, human, w)) == pytest.approx((1 + 1 + 3 + 4) / 4)
    assert float(pool_d1_d2(loss, torch.zeros(4, dtype=torch.bool), w)) == pytest.approx(
        float(pool_batch(loss, human, w)))
    assert float(pool_d1_d2(loss, torch.ones(4, dtype=torch.bool), w)) == pytest.approx(9 / 4)


def test_twin_q_target_bootstraps_on_truncated_but_not_on_terminated():
    q1, q2 = torch.tensor([5.0, 5.0, 1.0]), torch.tensor([4.0, 6.0, 2.0])
    r = torch.tensor([1.0, 1.0, 1.0])
    terminated = torch.tensor([True, False, False])  # row 1 is a truncated one: same as a mid-episode step
    y = twin_q_target(q1, q2, r, terminated, gamma=0.5)
    assert y.tolist() == [1.0, 1.0 + 0.5 * 5.0, 1.0 + 0.5 * 1.0]


def test_target_smoothing_noise_is_clipped_and_stays_in_action_range():
    g = torch.Generator().manual_seed(0)
    a = torch.zeros(1000, 2)
    out = smoothed_target_action(a, noise_std=10.0, noise_clip=0.5, generator=g)
    assert out.abs().max() == pytest.approx(0.5) and out.std() > 0.3
    assert torch.equal(smoothed_target_action(a, 0.0, 0.5, g), a)
    assert smoothed_target_action(torch.full((100, 2), 0.9), 1.0, 0.5, g).max() <= 1.0


def test_exploration_schedule_decays_linearly_from_1_to_0_05():
    assert exploration_std(0, 1.0, 0.05, 100) == 1.0
    assert exploration_std(50, 1.0, 0.05, 100) == pytest.approx(0.525)
    assert exploration_std(100, 1.0, 0.05, 100) == pytest.approx(0.05)
    assert exploration_std(10_000, 1.0, 0.05, 100) == pytest.approx(0.05)


def _tiny_batch(agent):
    # Rows 0, 1: RL (D1); row 2: human (D2).
    g = torch.Generator().manual_seed(3)
    return {
        "obs": torch.randn(3, OBS_DIM, generator=g),
        "action": torch.rand(3, ACT_DIM, generator=g) * 2 - 1,
        "reward": torch.tensor([1.0, -0.5, 0.25]),
        "next_obs": torch.randn(3, OBS_DIM, generator=g),
        "terminated": torch.tensor([False, True, False]),
        "truncated": torch.tensor([True, False, False]),
        "delta": torch.tensor([False, False, True]),
        "a_rl": torch.zeros(3, ACT_DIM),
        "a_h": torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.5, -0.5]]),
        "du_rl": torch.zeros(3),
        "du_h": torch.zeros(3),
        "weights": torch.tensor([1.0, 0.5, 0.8]),
    }


@pytest.mark.parametrize("q_normalize", [False, True])
def test_hiril_actor_loss_eq32_bc_only_on_human_rows_hand_checked(q_normalize):
    lam = 2.0
    agent = make_agent("hiril", (OBS_DIM,), ACT_DIM, small_config("hiril", bc_weight=lam, q_normalize=q_normalize))
    b = _tiny_batch(agent)
    state = agent.gen_learn.get_state()
    with torch.no_grad():
        pi = agent.actor(b["obs"])
        k = agent.config.biqn
        q = agent.critic.q_bar(b["obs"], pi, k.k_tau, k.k_theta, agent.gen_learn)
    bc_row2 = float(((pi[2] - b["a_h"][2]) ** 2).sum())
    q_term = -float(q[:2].mean())  # E_D1[-Q-bar]
    if q_normalize:  # TD3+BC: divided by mean |Q-bar(s, pi(s))| over the batch
        q_term /= float(q.abs().mean())
    expected = q_term + lam * bc_row2  # + lambda E_D2[||pi - a_H||^2]
    agent.gen_learn.set_state(state)
    out = agent._actor_step(b)
    assert out["actor_loss"] == pytest.approx(expected, rel=1e-5)
    assert out["bc_loss"] == pytest.approx(bc_row2, rel=1e-5)
    assert out["q_pi_mean"] == pytest.approx(float(q.mean()), rel=1e-5)


@pytest.mark.parametrize("algo", ["hiril", "iarl"])
def test_q_filtered_bc_clones_only_the_human_actions_the_critic_rates_above_the_policys(algo):
    """bc_filter="q" (Nair et al. 2018): a human row is cloned where Q-bar(s, a_H) > Q-bar(s, pi(s));
    one the critic rates below trains the actor by -Q-bar like a policy row. A known critic (Q = minus
    the squared distance to a* = [0.5, -0.5]) stands in for the learnt one."""
    lam, star = 2.0, torch.tensor([0.5, -0.5])
    agent = make_agent(algo, (OBS_DIM,), ACT_DIM, small_config(algo, bc_weight=lam, q_normalize=False, bc_filter="q"))
    agent._q_for_actor = lambda obs, act, noise=None: -((act - star) ** 2).sum(-1)  # noqa: SLF001 - the known critic
    b = _tiny_batch(agent)
    b = {k: torch.cat([v, v[2:]]) for k, v in b.items()}  # rows 2 and 3: human
    b["a_h"][2], b["a_h"][3] = star, torch.tensor([-1.0, 1.0])  # a*: above pi(s); the far corner: below
    with torch.no_grad():
        pi = agent.actor(b["obs"])
    q_pi = -((pi - star) ** 2).sum(-1)
    assert bool((q_pi[3] > -((b["a_h"][3] - star) ** 2).sum()) & (q_pi[2] < 0))  # the premise
    out = agent._actor_step(b)
    assert out["bc_kept"] == 0.5
    expected = -float(q_pi[[0, 1, 3]].mean()) + lam * float(((pi[2] - star) ** 2).sum())
    assert out["actor_loss"] == pytest.approx(expected, rel=1e-5)
    assert out["bc_loss"] == pytest.approx(float(((pi[2] - star) ** 2).sum()), rel=1e-5)


def test_the_q_filter_waits_bc_filter_after_updates_cloning_every_human_row_meanwhile():
    """bc_filter_after=N: the first N updates clone every human row (a young critic's ratings are not
    trusted yet), the filter runs from update N + 1 on. The known critic of the test above rejects row 3."""
    lam, star = 2.0, torch.tensor([0.5, -0.5])
    agent = make_agent("hiril", (OBS_DIM,), ACT_DIM, small_config("hiril", bc_weight=lam, q_normalize=False,
                                                                  bc_filter="q", bc_filter_after=4))
    agent._q_for_actor = lambda obs, act, noise=None: -((act - star) ** 2).sum(-1)  # noqa: SLF001 - the known critic
    b = _tiny_batch(agent)
    b = {k: torch.cat([v, v[2:]]) for k, v in b.items()}
    b["a_h"][2], b["a_h"][3] = star, torch.tensor([-1.0, 1.0])
    with torch.no_grad():
        pi = agent.actor(b["obs"])
    q_pi = -((pi - star) ** 2).sum(-1)
    bc = ((pi - b["a_h"]) ** 2).sum(-1)
    agent.n_updates = 4  # the update's own count: this actor step belongs to update 4, the last one that waits
    waiting = agent._actor_step(b)
    assert waiting["bc_kept"] is None
    assert waiting["actor_loss"] == pytest.approx(-float(q_pi[:2].mean()) + lam * float(bc[2:].mean()), rel=1e-5)
    agent.n_updates = 5  # the filter runs: a* (row 2) is above any pi(s), the far corner (row 3) below any
    assert agent._actor_step(b)["bc_kept"] == 0.5
    with pytest.raises(ValueError, match="bc_filter_after"):
        small_config("hiril", bc_filter="q", bc_filter_after=-1)


def test_a_h_of_rl_rows_never_reaches_the_actor():
    def one_step(a_h_rl_rows):
        agent = make_agent("hiril", (OBS_DIM,), ACT_DIM, small_config("hiril"))
        b = _tiny_batch(agent)
        b["a_h"][:2] = a_h_rl_rows
        agent._actor_step(b)
        return [p.detach().clone() for p in agent.actor.parameters()]

    a, c = one_step(0.0), one_step(0.9)
    assert all(torch.equal(x, y) for x, y in zip(a, c))


def test_no_bc_ablation_drops_the_bc_term():
    agent = make_agent("hiril", (OBS_DIM,), ACT_DIM, small_config("hiril", bc=False))
    b = _tiny_batch(agent)
    state = agent.gen_learn.get_state()
    with torch.no_grad():
        k = agent.config.biqn
        q = agent.critic.q_bar(b["obs"], agent.actor(b["obs"]), k.k_tau, k.k_theta, agent.gen_learn)
    agent.gen_learn.set_state(state)
    out = agent._actor_step(b)
    assert out["actor_loss"] == pytest.approx(-float(q[:2].mean()), rel=1e-5) and out["bc_loss"] is None


@pytest.mark.parametrize("pooling", ["per_set", "batch"])
def test_hiril_critic_loss_eq29_hand_checked(pooling):
    agent = make_agent("hiril", (OBS_DIM,), ACT_DIM, small_config("hiril", critic_pooling=pooling))
    b = _tiny_batch(agent)
    next_act = torch.zeros(3, ACT_DIM)
    k, g = agent.config.biqn, agent.gen_learn
    state = g.get_state()
    with torch.no_grad():
        target = biqn_td_target(agent.critic_target, b["reward"], b["next_obs"], next_act, b["terminated"],
                                agent.config.gamma, k.k_theta, k.k_tau, g)
        drop = agent.config.target_drop  # the default's TQC truncation: the k_tau - drop lowest per theta
        assert drop == 2
        target = target.sort(dim=-1).values[..., : k.k_tau - drop]
        taus = agent.critic.sample_taus(3, k.k_tau, g)
        z = agent.critic(b["obs"], b["action"], taus, k.k_theta, g)
        _, per_row = quantile_huber_loss(z, target, taus, k.kappa)
        kl = float(agent.critic.kl())
    w = b["weights"]
    if pooling == "per_set":
        data = float((w[:2] * per_row[:2]).mean() + w[2] * per_row[2])  # E_D1 + E_D2
    else:
        data = float((w * per_row).mean())
    g.set_state(state)
    step = agent._critic_step(b, next_act)
    assert float(step.loss.detach()) == pytest.approx(data + k.kl_weight * kl, rel=1e-5)
    # Eq. (27) on the mean return: mean(target) - mean(Z); row 1 is terminated, so its target is r.
    np.testing.assert_allclose(step.td_error.numpy(), (target.mean((1, 2)) - z.mean((1, 2))).numpy(), rtol=1e-5)
    assert torch.allclose(target[1], torch.full_like(target[1], -0.5))
