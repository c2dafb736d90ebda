"""BIQN critic + DU cost benchmark (issue 3). Run: python bench/biqn.py [--sweep]

Measures, side by side in one process with torch.set_num_threads(threads):
  * DU latency for one state-action (K_theta = K_tau = 8) and for a batch of 16;
  * a full HiRIL update (BIQN critic loss Eq. 15 with M = k_theta, N = N' = k_tau, target
    critic + target actor, delayed actor with Q-bar Eq. 14 + BC Eq. 32, Adam, Polyak)
    vs a TD3 update (twin critic MSE, target policy smoothing, delayed actor) of the same
    widths at batch 128, kinematic observations. Updates are timed in alternating blocks
    so background load hits both alike; the per-update figure averages critic-only and
    critic+actor steps (policy delay 2).
Ends with ONE JSON line; also writes it to --out.
"""

from __future__ import annotations

import copy
import json
import os
import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import tyro
from torch import Tensor, nn

from hiril.nets import Actor, BIQNConfig, BIQNCritic, TwinQ, biqn_critic_loss, hiril_actor_loss
from hiril.risk import dual_uncertainty


@dataclass(frozen=True)
class BenchConfig:
    obs_dim: int = 40
    """Kinematic observation size D."""
    act_dim: int = 2
    """Action size (steer, accel)."""
    batch: int = 128
    """Update batch size (Table A1)."""
    threads: int = 2
    """torch.set_num_threads."""
    blocks: int = 15
    """Alternating timing blocks per update variant."""
    steps_per_block: int = 20
    """Updates per block (even: half of them include the delayed actor update)."""
    du_calls: int = 3000
    """DU calls timed for the p50/p99 latency."""
    bayesian_layers: int = 1
    """BIQN layout benchmarked for the headline numbers: Bayesian FC layers from the output."""
    head_layers: int = 1
    """BIQN layout: FC layers after the tau merge."""
    shared_taus: bool = True
    """BIQN layout: one set of taus per batch (embedded once) instead of one per state."""
    sweep: bool = False
    """Also time the update for other layouts: bayesian_layers 1..4 (4 = all FC) and head_layers 1, 2."""
    seed: int = 0
    out: Path = Path("bench/results/biqn.json")
    """Where the final JSON line is also written."""


class Batch(NamedTuple):
    obs: Tensor
    act: Tensor
    reward: Tensor
    next_obs: Tensor
    done: Tensor
    weights: Tensor
    human_act: Tensor
    is_human: Tensor


def make_batch(cfg: BenchConfig, g: torch.Generator) -> Batch:
    b, d, a = cfg.batch, cfg.obs_dim, cfg.act_dim
    return Batch(
        torch.randn(b, d, generator=g), torch.rand(b, a, generator=g) * 2 - 1, torch.randn(b, generator=g),
        torch.randn(b, d, generator=g), (torch.rand(b, generator=g) < 0.05).float(),
        torch.rand(b, generator=g) + 0.5, torch.rand(b, a, generator=g) * 2 - 1, torch.rand(b, generator=g) < 0.3,
    )


def polyak_(net: nn.Module, target: nn.Module, tau: float) -> None:
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(net.parameters()), tau)


def smoothed_target_action(actor: nn.Module, next_obs: Tensor, g: torch.Generator) -> Tensor:
    """TD3 target policy smoothing: clip(pi'(s') + clip(N(0, 0.2), -0.5, 0.5), -1, 1)."""
    with torch.no_grad():
        a = actor(next_obs)
        noise = (torch.randn(a.shape, generator=g) * 0.2).clamp(-0.5, 0.5)
        return (a + noise).clamp(-1.0, 1.0)


def actor_step_(actor: nn.Module, opt: torch.optim.Optimizer, loss: Tensor) -> None:
    """Gradient w.r.t. the actor only (no wasted critic weight grads), then Adam."""
    params = [p for p in actor.parameters()]
    grads = torch.autograd.grad(loss, params)
    for p, gr in zip(params, grads):
        p.grad = gr
    opt.step()


class HirilNets:
    def __init__(self, cfg: BenchConfig, bcfg: BIQNConfig, g: torch.Generator) -> None:
        self.critic = BIQNCritic((cfg.obs_dim,), cfg.act_dim, bcfg, generator=g)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor = Actor((cfg.obs_dim,), cfg.act_dim, bcfg.hidden, generator=g)
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=5e-4, fused=True)  # Table A1
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=2e-4, fused=True)


def hiril_update_step(n: HirilNets, b: Batch, step: int, g: torch.Generator, gamma: float = 0.95,
                      polyak: float = 0.005, policy_delay: int = 2, bc_weight: float = 1.0) -> float:
    """One HiRIL learner step (Algorithm 1 lines 16-22); returns the critic loss."""
    next_act = smoothed_target_action(n.target_actor, b.next_obs, g)
    out = biqn_critic_loss(n.critic, n.target_critic, b.obs, b.act, b.reward, b.next_obs, next_act, b.done,
                           gamma, weights=b.weights, generator=g)
    n.critic_opt.zero_grad(set_to_none=True)
    out.loss.backward()
    n.critic_opt.step()
    if step % policy_delay == 0:
        pi = n.actor(b.obs)
        q_bar = n.critic.q_bar(b.obs, pi, generator=g)  # Eq. (14)
        actor_step_(n.actor, n.actor_opt, hiril_actor_loss(q_bar, pi, b.human_act, b.is_human, bc_weight))
        polyak_(n.critic, n.target_critic, polyak)
        polyak_(n.actor, n.target_actor, polyak)
    return float(out.loss.detach())


class TD3Nets:
    def __init__(self, cfg: BenchConfig, hidden: tuple[int, ...], g: torch.Generator) -> None:
        self.q = TwinQ((cfg.obs_dim,), cfg.act_dim, hidden, generator=g)
        self.target_q = copy.deepcopy(self.q).requires_grad_(False)
        self.actor = Actor((cfg.obs_dim,), cfg.act_dim, hidden, generator=g)
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_opt = torch.optim.Adam(self.q.parameters(), lr=5e-4, fused=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=2e-4, fused=True)


def td3_update_step(n: TD3Nets, b: Batch, step: int, g: torch.Generator, gamma: float = 0.95,
                    polyak: float = 0.005, policy_delay: int = 2) -> float:
    """One TD3 step (Fujimoto et al. 2018) with PER weights; returns the critic loss."""
    next_act = smoothed_target_action(n.target_actor, b.next_obs, g)
    with torch.no_grad():
        q1t, q2t = n.target_q(b.next_obs, next_act)
        y = b.reward + gamma * (1.0 - b.done) * torch.minimum(q1t, q2t)
    q1, q2 = n.q(b.obs, b.act)
    loss = (b.weights * ((q1 - y) ** 2 + (q2 - y) ** 2)).mean()
    n.critic_opt.zero_grad(set_to_none=True)
    loss.backward()
    n.critic_opt.step()
    if step % policy_delay == 0:
        actor_step_(n.actor, n.actor_opt, -n.q.q1(b.obs, n.actor(b.obs)).mean())
        polyak_(n.q, n.target_q, polyak)
        polyak_(n.actor, n.target_actor, polyak)
    return float(loss.detach())


def time_updates(fns: dict[str, object], cfg: BenchConfig, b: Batch) -> dict[str, float]:
    """Median over alternating blocks of the mean ms per update, for each named step function."""
    per: dict[str, list[float]] = {k: [] for k in fns}
    step = {k: 0 for k in fns}
    for blk in range(cfg.blocks + 1):  # block 0 = warm-up
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(cfg.steps_per_block):
                fn(b, step[name])  # type: ignore[operator]
                step[name] += 1
            if blk > 0:
                per[name].append((time.perf_counter() - t0) * 1e3 / cfg.steps_per_block)
    return {k: statistics.median(v) for k, v in per.items()}


def time_du(critic: BIQNCritic, cfg: BenchConfig, batch: int, g: torch.Generator) -> tuple[list[float], list[float]]:
    """Sorted wall-clock and thread-CPU ms per DU call (CPU time excludes time descheduled)."""
    obs = torch.randn(batch, cfg.obs_dim, generator=g)
    act = torch.rand(batch, cfg.act_dim, generator=g) * 2 - 1
    wall, cpu = [], []
    for i in range(cfg.du_calls + 200):
        t0, c0 = time.perf_counter(), time.thread_time()
        dual_uncertainty(critic, obs, act, 8, 8, generator=g)
        if i >= 200:
            wall.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.thread_time() - c0) * 1e3)
    return sorted(wall), sorted(cpu)


def time_du_fast(critic: BIQNCritic, cfg: BenchConfig, batch: int, seed: int) -> list[float]:
    """Sorted wall-clock ms per DU call on the NumPy mirror (hiril.nets.fast, what agents use for
    up to MAX_ROWS states): same critic, same K_theta = K_tau = 8, same estimator."""
    from hiril.nets.actor import Actor
    from hiril.nets.fast import FastPolicy
    from hiril.risk import DUMode, du_numpy

    fast = FastPolicy(Actor((cfg.obs_dim,), cfg.act_dim, critic.config.hidden), critic)
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((batch, cfg.obs_dim), dtype=np.float32)
    act = rng.uniform(-1, 1, (batch, cfg.act_dim)).astype(np.float32)
    wall = []
    for i in range(cfg.du_calls + 200):
        t0 = time.perf_counter()
        z = fast.critic_z(obs, act, rng.random(8, dtype=np.float32), fast.bayes_samples(8, rng))
        du_numpy(z.astype(np.float64), DUMode.DUAL, 0.0)
        if i >= 200:
            wall.append((time.perf_counter() - t0) * 1e3)
    return sorted(wall)


def layout_key(bayesian_layers: int, head_layers: int, shared_taus: bool) -> str:
    """e.g. hiril_B1H2s = 1 Bayesian layer, 2 FC layers after the merge, shared taus ('p': per-state)."""
    return f"hiril_B{bayesian_layers}H{head_layers}{'s' if shared_taus else 'p'}"


def pct(xs: list[float], q: float) -> float:
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def main(cfg: BenchConfig) -> dict[str, float]:
    torch.set_num_threads(cfg.threads)
    g = torch.Generator().manual_seed(cfg.seed)
    bcfg = BIQNConfig(bayesian_layers=cfg.bayesian_layers, head_layers=cfg.head_layers,
                      shared_taus=cfg.shared_taus)
    main_key = layout_key(cfg.bayesian_layers, cfg.head_layers, cfg.shared_taus)
    b = make_batch(cfg, g)
    hiril = HirilNets(cfg, bcfg, g)
    td3 = TD3Nets(cfg, bcfg.hidden, g)
    load = os.getloadavg()[0]
    du1, du1_cpu = time_du(hiril.critic, cfg, 1, g)
    du16, du16_cpu = time_du(hiril.critic, cfg, 16, g)
    fast1, fast16 = time_du_fast(hiril.critic, cfg, 1, cfg.seed), time_du_fast(hiril.critic, cfg, 16, cfg.seed)
    print(f"load average (1 min) at start: {load:.2f} on {os.cpu_count()} CPUs")
    print(f"DU (K_theta=K_tau=8, {cfg.threads} threads)  wall: batch 1 p50 {pct(du1, .5):.3f} "
          f"p99 {pct(du1, .99):.3f} ms"
          f" | batch 16 p50 {pct(du16, .5):.3f} p99 {pct(du16, .99):.3f} ms")
    print(f"                              thread CPU: batch 1 p50 {pct(du1_cpu, .5):.3f} p99 "
          f"{pct(du1_cpu, .99):.3f} ms | batch 16 p50 {pct(du16_cpu, .5):.3f} p99 {pct(du16_cpu, .99):.3f} ms")
    print(f"DU on the NumPy mirror (hiril.nets.fast) wall: batch 1 p50 {pct(fast1, .5):.3f} p99 {pct(fast1, .99):.3f} "
          f"ms | batch 16 p50 {pct(fast16, .5):.3f} ms | torch / NumPy p50 {pct(du1, .5) / pct(fast1, .5):.2f}")
    fns: dict[str, object] = {
        "td3": lambda bb, s: td3_update_step(td3, bb, s, g),
        main_key: lambda bb, s: hiril_update_step(hiril, bb, s, g),
    }
    if cfg.sweep:
        all_fc = len(bcfg.hidden) + 1
        layouts = [(all_fc, 2, False), (all_fc, 2, True), (2, 2, True), (1, 2, False), (1, 2, True),
                   (1, 1, False), (1, 1, True)]
        for k, hl, sh in layouts:
            key = layout_key(k, hl, sh)
            if key != main_key:
                nets = HirilNets(cfg, replace(bcfg, bayesian_layers=k, head_layers=hl, shared_taus=sh), g)
                fns[key] = lambda bb, s, nets=nets: hiril_update_step(nets, bb, s, g)
    ms = time_updates(fns, cfg, b)
    td3_ms = ms["td3"]
    print(f"update ms at batch {cfg.batch} (median of {cfg.blocks} alternating blocks):")
    for k, v in ms.items():
        print(f"  {k:12s} {v:7.3f} ms   ratio vs td3 {v / td3_ms:5.2f}")
    main_ms = ms[main_key]
    result = {
        "du_p50_ms": round(pct(du1, .5), 4), "du_p99_ms": round(pct(du1, .99), 4),
        "du_batch16_p50_ms": round(pct(du16, .5), 4), "du_cpu_p99_ms": round(pct(du1_cpu, .99), 4),
        "du_batch16_cpu_p50_ms": round(pct(du16_cpu, .5), 4),
        "du_fast_p50_ms": round(pct(fast1, .5), 4), "du_fast_p99_ms": round(pct(fast1, .99), 4),
        "du_fast_batch16_p50_ms": round(pct(fast16, .5), 4),
        "du_torch_over_fast_p50": round(pct(du1, .5) / pct(fast1, .5), 3), "load_avg_1min": round(load, 2),
        "biqn_update_ms": round(main_ms, 4),
        "td3_update_ms": round(td3_ms, 4), "update_cost_ratio": round(main_ms / td3_ms, 4),
        "bayesian_layers": cfg.bayesian_layers, "head_layers": cfg.head_layers,
        "shared_taus": cfg.shared_taus, "threads": cfg.threads, "batch": cfg.batch,
    }
    if cfg.sweep:
        result["sweep_ratio"] = {k: round(v / td3_ms, 3) for k, v in ms.items() if k != "td3"}  # type: ignore[assignment]
    line = json.dumps(result)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    cfg.out.write_text(line + "\n")
    print(line)
    return result


if __name__ == "__main__":
    main(tyro.cli(BenchConfig))
