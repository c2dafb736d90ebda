import pytest
import torch

from hiril.nets import BIQNConfig, BIQNCritic, biqn_critic_loss, hiril_actor_loss, quantile_huber_loss
from hiril.nets.bayes import softplus_inverse
from hiril.nets.losses import huber


def quantile_huber_terms(z_pred: torch.Tensor, z_target: torch.Tensor, taus: torch.Tensor,
                         kappa: float) -> torch.Tensor:
    """The test oracle, Eq. (13) read off the paper: rho^{tau_i}_kappa(delta^{tau_i, tau'_j}(theta_m))
    -> [B, M, N, N'].

    Differentiable by plain autograd; quantile_huber_loss computes the same sums with a
    hand-written backward (tests check the two agree, values and gradients).
    """
    # Eq. (13): delta^{tau_i, tau'_j} = target_j - pred_i.   batch x M x N x N'
    u = z_target.detach().unsqueeze(-2) - z_pred.unsqueeze(-1)
    # |tau_i - 1{u < 0}|                                    batch x 1 x N x 1 -> broadcast
    tau_weight = (taus[:, None, :, None] - (u.detach() < 0).to(u.dtype)).abs()
    return tau_weight * huber(u, kappa) / kappa


def test_hand_computed_pairs():
    # pred quantiles 0 (tau=.25), 1 (tau=.75); targets .5, 3; kappa 1.
    # i=0: u=.5 -> .25*.125 ; u=3 -> .25*2.5   mean_j = .328125
    # i=1: u=-.5 -> .25*.125; u=2 -> .75*1.5   mean_j = .578125   sum_i = .90625
    loss, per = quantile_huber_loss(torch.tensor([[[0.0, 1.0]]]), torch.tensor([[[0.5, 3.0]]]),
                                    torch.tensor([[0.25, 0.75]]), kappa=1.0)
    assert per.tolist() == pytest.approx([0.90625])
    assert loss.item() == pytest.approx(0.90625)


def _tiny_fixed_critic() -> BIQNCritic:
    """Z(s, a, tau) = 2 * relu(s + a) * (1 + cos(pi tau)) + 0.5 with (numerically) zero weight noise."""
    cfg = BIQNConfig(hidden=(1, 1), n_cos=1, head_layers=1, bayesian_layers=1, kl_weight=0.0)
    critic = BIQNCritic((1,), 1, cfg)
    with torch.no_grad():
        for layer in critic.fc[:2]:
            layer.weight.fill_(1.0)
            layer.bias.zero_()
        critic.embedding.linear.weight.fill_(1.0)
        critic.embedding.linear.bias.fill_(1.0)
        out = critic.fc[2]
        out.weight_mu.fill_(2.0)
        out.bias_mu.fill_(0.5)
        out.weight_rho.fill_(softplus_inverse(1e-12))
        out.bias_rho.fill_(softplus_inverse(1e-12))
    return critic


def test_hand_computed_loss_and_gradient_for_a_tiny_fixed_network():
    critic = _tiny_fixed_critic()
    obs, act = torch.tensor([[0.25]]), torch.tensor([[0.25]])
    taus = torch.tensor([[1.0 / 3.0, 0.5]])  # 1 + cos(pi tau) = 1.5, 1.0
    z = critic(obs, act, taus, n_theta=3)  # Z = 2 * 0.5 * 1.5 + .5 = 2.0 and 2 * 0.5 * 1 + .5 = 1.5
    assert torch.allclose(z, torch.tensor([[[2.0, 1.5]] * 3]), atol=1e-6)
    target = torch.full((1, 3, 2), 2.5)  # one-step, done: target = reward = 2.5
    loss, per = quantile_huber_loss(z, target, taus, kappa=1.0)
    # i=0: u = .5, weight 1/3, Huber .125 -> 1/24; i=1: u = 1, weight .5, Huber .5 -> .25
    assert loss.item() == pytest.approx(1 / 24 + 0.25, rel=1e-5)
    loss.backward()
    # d loss / d b = -sum_i w_i * clamp(u_i) = -(1/3 * .5 + .5 * 1)
    assert critic.fc[2].bias_mu.grad.item() == pytest.approx(-(1 / 6 + 0.5), rel=1e-5)


@pytest.mark.parametrize("kappa", [1.0, 0.3])
def test_fused_loss_matches_the_readable_reference_values_and_gradients(kappa):
    g = torch.Generator().manual_seed(0)
    z_pred = torch.randn(6, 3, 5, generator=g, dtype=torch.float64).requires_grad_()
    z_target = 2 * torch.randn(6, 3, 4, generator=g, dtype=torch.float64)  # many |u| > kappa
    taus = torch.rand(6, 5, generator=g, dtype=torch.float64)
    w = torch.rand(6, generator=g, dtype=torch.float64)
    loss, per = quantile_huber_loss(z_pred, z_target, taus, kappa, w)
    (grad,) = torch.autograd.grad(loss, z_pred)
    ref_per = quantile_huber_terms(z_pred, z_target, taus, kappa).mean(-1).sum(-1).mean(-1)
    (ref_grad,) = torch.autograd.grad((w * ref_per).mean(), z_pred)
    assert torch.allclose(per, ref_per, atol=1e-12)
    assert torch.allclose(loss, (w * ref_per).mean(), atol=1e-12)
    assert torch.allclose(grad, ref_grad, atol=1e-12)
    assert torch.autograd.gradcheck(lambda p: quantile_huber_loss(p, z_target, taus, kappa)[1], (z_pred,))


def test_huber_pieces():
    u = torch.tensor([-3.0, -1.0, -0.5, 0.0, 0.5, 2.0])
    assert huber(u, 1.0).tolist() == pytest.approx([2.5, 0.5, 0.125, 0.0, 0.125, 1.5])


def test_importance_weights_scale_the_loss_not_the_per_sample_values():
    g = torch.Generator().manual_seed(1)
    z_pred, z_target, taus = torch.randn(4, 2, 3, generator=g), torch.randn(4, 2, 3, generator=g), torch.rand(4, 3)
    _, per = quantile_huber_loss(z_pred, z_target, taus)
    w = torch.tensor([0.0, 1.0, 2.0, 0.5])
    loss_w, per_w = quantile_huber_loss(z_pred, z_target, taus, weights=w)
    assert torch.equal(per, per_w)
    assert loss_w.item() == pytest.approx((w * per).mean().item())


def test_target_receives_no_gradient():
    z_pred = torch.randn(2, 2, 3, requires_grad=True)
    z_target = torch.randn(2, 2, 3, requires_grad=True)
    quantile_huber_loss(z_pred, z_target, torch.rand(2, 3))[0].backward()
    assert z_pred.grad is not None and z_target.grad is None


def test_loss_shape_errors():
    with pytest.raises(ValueError, match="z_pred must be"):
        quantile_huber_loss(torch.zeros(2, 3), torch.zeros(2, 3), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="taus must be"):
        quantile_huber_loss(torch.zeros(2, 1, 3), torch.zeros(2, 1, 3), torch.zeros(2, 4))
    with pytest.raises(ValueError, match="weights must be"):
        quantile_huber_loss(torch.zeros(2, 1, 3), torch.zeros(2, 1, 3), torch.zeros(2, 3), weights=torch.ones(3))
    with pytest.raises(ValueError, match="kappa"):
        quantile_huber_loss(torch.zeros(2, 1, 3), torch.zeros(2, 1, 3), torch.zeros(2, 3), kappa=0.0)


def test_biqn_critic_loss_on_terminal_transitions_targets_the_reward_and_adds_kl():
    g = torch.Generator().manual_seed(2)
    critic = BIQNCritic((3,), 1, BIQNConfig(kl_weight=0.01), generator=g)
    target = BIQNCritic((3,), 1, BIQNConfig(kl_weight=0.01), generator=g)
    obs, act, nxt = torch.randn(5, 3), torch.rand(5, 1), torch.randn(5, 3)
    reward, done = torch.arange(5.0), torch.ones(5)
    out = biqn_critic_loss(critic, target, obs, act, reward, nxt, torch.rand(5, 1), done, 0.95,
                           generator=torch.Generator().manual_seed(3))
    g2 = torch.Generator().manual_seed(3)
    target.sample_taus(5, 8, g2)  # replay the same draws: target taus, target thetas, then ours
    target(nxt, torch.rand(5, 1), torch.rand(5, 8), 8, g2)
    taus = critic.sample_taus(5, 8, g2)
    z = critic(obs, act, taus, 8, g2)
    expected, per = quantile_huber_loss(z, reward[:, None, None].expand(5, 8, 8), taus, 1.0)
    assert torch.allclose(out.quantile_loss, expected) and torch.allclose(out.per_sample, per)
    assert torch.allclose(out.td_error, reward - z.mean(dim=(1, 2)).detach(), atol=1e-5)
    assert out.loss.item() == pytest.approx(expected.item() + 0.01 * critic.kl().item(), rel=1e-5)
    out.loss.backward()
    assert all(p.grad is None for p in target.parameters())


def test_hiril_actor_loss_eq32_by_hand():
    q = torch.tensor([1.0, 2.0, 3.0, 4.0])
    pi = torch.zeros(4, 2)
    a_h = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [0.5, 0.0]])
    is_h = torch.tensor([False, False, True, True])
    # D1 = {0, 1}: -mean(1, 2) = -1.5; D2 = {2, 3}: mean(2, .25) = 1.125; lambda = 2
    assert hiril_actor_loss(q, pi, a_h, is_h, 2.0).item() == pytest.approx(-1.5 + 2 * 1.125)
    assert hiril_actor_loss(q, pi, a_h, torch.zeros(4, dtype=torch.bool), 2.0).item() == pytest.approx(-2.5)
    with pytest.raises(ValueError, match="bc_weight"):
        hiril_actor_loss(q, pi, a_h, is_h, -1.0)


def test_hiril_actor_loss_q_normalized_by_hand_and_scale_free():
    q = torch.tensor([1.0, 2.0, 3.0, 4.0])
    pi = torch.zeros(4, 2)
    a_h = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [0.5, 0.0]])
    is_h = torch.tensor([False, False, True, True])
    # mean |Q| over the batch = 2.5: the D1 term -1.5 becomes -0.6; the BC term is unchanged.
    assert hiril_actor_loss(q, pi, a_h, is_h, 2.0, q_normalize=True).item() == pytest.approx(-0.6 + 2 * 1.125)

    # The gradient reaching the actor does not depend on the return scale (TD3+BC's point).
    def grads(scale: float) -> torch.Tensor:
        p = torch.full((4, 2), 0.1, requires_grad=True)
        qq = scale * (p ** 2).sum(-1) + scale  # a Q that depends on the action
        hiril_actor_loss(qq, p, a_h, is_h, 1.0, q_normalize=True).backward()
        return p.grad
    torch.testing.assert_close(grads(1.0), grads(50.0))
    p = torch.full((4, 2), 0.1, requires_grad=True)
    hiril_actor_loss(50 * (p ** 2).sum(-1) + 50, p, a_h, is_h, 1.0).backward()
    assert not torch.allclose(p.grad, grads(1.0))  # unnormalised: the Q term grows with the scale
