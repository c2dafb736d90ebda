"""KL-weight experiment for the BIQN posterior (issue 3): does epistemic DU survive training?

One-step task (gamma = 0, target = reward): obs x in R^4, action a in R^1, trained only on a
narrow slice x ~ U(-0.25, 0.25)^4, a ~ U(-1, 1), reward r = sum(x) + a + mixture noise
(+/-0.5 with prob 1/2 each, plus N(0, 0.1^2)). For every kl_weight and layout we report,
after `steps` and after 4 x `steps` updates: mean posterior sigma of the Bayesian layers,
epistemic DU in the slice and far outside it (x = 3, a = 0), their ratio, and aleatoric DU
vs the true noise variance 0.26. Run: python bench/biqn_kl.py [--steps 400]
Ends with ONE JSON line.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass

import torch
import tyro

from hiril.nets import BIQNConfig, BIQNCritic, quantile_huber_loss
from hiril.risk import DUMode, dual_uncertainty


@dataclass(frozen=True)
class KLConfig:
    steps: int = 400
    """Updates before the first measurement (then 3 x more)."""
    kl_weights: tuple[float, ...] = (0.0, 1e-4, 1e-3, 1e-2, 1e-1)
    """KL weights to compare (BIQNConfig.kl_weight)."""
    bayesian_layers: tuple[int, ...] = (1, 2)
    """Layouts to compare: number of Bayesian FC layers from the output."""
    head_layers: int = 1
    """BIQNConfig.head_layers for every run."""
    shared_taus: bool = True
    """BIQNConfig.shared_taus for every run."""
    batch: int = 128
    seed: int = 0
    threads: int = 2


def sample_task(n: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    x = (torch.rand(n, 4, generator=g) - 0.5) * 0.5
    a = torch.rand(n, 1, generator=g) * 2 - 1
    sign = torch.where(torch.rand(n, generator=g) < 0.5, -0.5, 0.5)
    r = x.sum(-1) + a[:, 0] + sign + 0.1 * torch.randn(n, generator=g)
    return x, a, r


def measure(critic: BIQNCritic, g: torch.Generator) -> dict[str, float]:
    x_in, a_in, _ = sample_task(256, g)
    x_out = torch.full((256, 4), 3.0)
    a_out = torch.zeros(256, 1)
    ep_in = dual_uncertainty(critic, x_in, a_in, 8, 8, DUMode.EPISTEMIC, g).mean().item()
    ep_out = dual_uncertainty(critic, x_out, a_out, 8, 8, DUMode.EPISTEMIC, g).mean().item()
    al_in = dual_uncertainty(critic, x_in, a_in, 8, 32, DUMode.ALEATORIC, g).mean().item()
    sig = torch.cat([torch.cat([s.flatten() for s in layer.sigmas()]) for layer in critic.bayes_layers()])
    return {"sigma_mean": sig.mean().item(), "ep_in": ep_in, "ep_out": ep_out,
            "ratio": ep_out / max(ep_in, 1e-12), "aleatoric": al_in}


def train(critic: BIQNCritic, opt: torch.optim.Optimizer, steps: int, batch: int, g: torch.Generator) -> None:
    cfg = critic.config
    for _ in range(steps):
        x, a, r = sample_task(batch, g)
        taus = critic.sample_taus(batch, cfg.k_tau, g)
        z = critic(x, a, taus, cfg.k_theta, g)  # [B, M, N]
        target = r[:, None, None].expand(batch, cfg.k_theta, cfg.k_tau)
        loss, _ = quantile_huber_loss(z, target, taus, cfg.kappa)
        if cfg.kl_weight > 0:
            loss = loss + cfg.kl_weight * critic.kl()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()


def main(cfg: KLConfig) -> list[dict[str, float]]:
    torch.set_num_threads(cfg.threads)
    rows = []
    for bl in cfg.bayesian_layers:
        for kw in cfg.kl_weights:
            g = torch.Generator().manual_seed(cfg.seed)
            critic = BIQNCritic((4,), 1, BIQNConfig(bayesian_layers=bl, kl_weight=kw, head_layers=cfg.head_layers,
                                                          shared_taus=cfg.shared_taus), generator=g)
            opt = torch.optim.Adam(critic.parameters(), lr=5e-4)
            t0 = time.perf_counter()
            train(critic, opt, cfg.steps, cfg.batch, g)
            m1 = measure(critic, g)
            train(critic, opt, 3 * cfg.steps, cfg.batch, g)
            m2 = measure(critic, g)
            row = {"bayesian_layers": bl, "head_layers": cfg.head_layers, "shared_taus": cfg.shared_taus,
                   "kl_weight": kw, **{f"{k}@1": round(v, 5) for k, v in m1.items()},
                   **{f"{k}@4": round(v, 5) for k, v in m2.items()}, "s": round(time.perf_counter() - t0, 1)}
            rows.append(row)
            print(f"B{bl}H{cfg.head_layers}{'s' if cfg.shared_taus else 'p'} kl={kw:<7g} | "
                  f"sigma {m1['sigma_mean']:.4f} -> {m2['sigma_mean']:.4f} | ep_in "
                  f"{m1['ep_in']:.2e} -> {m2['ep_in']:.2e} | ep_out {m1['ep_out']:.2e} -> {m2['ep_out']:.2e} | "
                  f"ratio {m1['ratio']:.1f} -> {m2['ratio']:.1f} | aleatoric {m1['aleatoric']:.3f} -> "
                  f"{m2['aleatoric']:.3f} (true 0.26)", flush=True)
    print(json.dumps({"kl_sweep": rows}))
    return rows


if __name__ == "__main__":
    main(tyro.cli(KLConfig))
