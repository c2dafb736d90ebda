"""One learner update of the real agents, part by part (issue 23). Run: python bench/update.py

Times ``agent.update(replay)`` of HiRILAgent and TD3Agent (their library defaults: batch 128,
BIQN 8 x 8 samples, Table A1 widths) on a full replay (38,400 synthetic transitions, 30%
human rows, flat observations of --obs-dim), everything from the sum-tree sampling to the
priority write-back. The two agents run in alternating blocks so background load hits both
alike; each block's figure is its mean per update (critic-only and critic+actor steps, policy
delay 2), the headline is the median over blocks, as wall clock and as this thread's CPU time
(``time.thread_time``: the time the update computed, without the time the OS ran someone
else; on a loaded machine the figure to compare).

Parts, from extra blocks in which the agent's phase methods are wrapped with timers (each
part's own time, nested parts excluded), as CPU ms per update:

    sample          replay.sample (sum-tree find, IS weights, row gather) + batch to torch
    target_actor    pi'(s') + smoothing noise
    target_critic   the target critic's forward on (s', a')
    critic_forward  the online critic's forward and the loss (Eq. 13/15 or TD3's MSE, KL)
    critic_backward loss.backward() + the gradient norm
    critic_adam     the critic's Adam step
    priorities      td error to NumPy, Eq. (27)/(28), sum-tree write-back
    actor           Q-bar(s, pi(s)) / Q1 and Eq. (32) (every policy_delay-th update)
    actor_backward  its backward; actor_adam: its Adam step
    polyak          both target networks' soft update
    other           the rest (the stats returned)

``--ab-steps N`` instead runs N same-seed updates of each agent on a smaller replay
(4,000 rows) and writes the per-step stats (critic loss, mean |TD|, mean priority, critic
grad norm, mean IS weight, actor loss) to ``--ab-out``; with ``--ab-ref FILE`` it compares
them to a file written by another code path (e.g. an older commit) and reports the largest
relative difference per column.
``--compile`` also times torch.compile'd twins of both agents (``AgentConfig.compile``; their
first two updates, which compile, are timed apart as ``*_compile_s``; no part timers inside a
compiled graph), and with ``--ab-steps`` runs the A/B on compiled agents.
``--device cuda`` (cuda:N, mps) runs the agents there (AgentConfig.device, as hiril.learner
--device does): the replay stays in NumPy and each batch is moved over, as in training. Every
update ends by reading its td errors back to the CPU, so the wall figures (and updates/s) are
complete; the CPU and part figures then time the host's side only (kernels run asynchronously).
Also counts the matmul FLOPs of an update (torch's flop counter) and times a 512^3 matmul at the
same thread count: ``*_mflop_per_update``, ``matmul_gflops``, ``*_achieved_gflops`` and
``*_flop_floor_ms`` (the FLOPs at the matmul rate: what the arithmetic alone would take).
Ends with ONE JSON line; also writes it to --out.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import tyro

import hiril.agents.base as base
from hiril.agents.base import AgentConfig, BaseAgent, require_device
from hiril.agents.hiril import HiRILAgent, HiRILConfig
from hiril.agents.td3 import TD3Agent, TD3Config
from hiril.replay.buffer import ReplayBuffer, ReplayConfig, Transition

AB_COLUMNS = ("critic_loss", "td_abs_mean", "priority_mean", "critic_grad_norm", "is_weight_mean", "actor_loss")


@dataclass(frozen=True)
class BenchConfig:
    obs_dim: int = 66
    """Kinematic observation size D (66: the driving env's)."""
    act_dim: int = 2
    """Action size (steer, accel)."""
    threads: int = 2
    """torch.set_num_threads."""
    blocks: int = 10
    """Alternating timing blocks per agent (and as many with the part timers)."""
    steps_per_block: int = 20
    """Updates per block (even: half of them include the delayed actor update)."""
    seed: int = 0
    device: str = AgentConfig.device
    """Torch device of the agents: cpu, cuda, cuda:N or mps (refused at once where this machine lacks it)."""
    compile: bool = False
    """Also time torch.compile'd twins of both agents (AgentConfig.compile) in the same alternating
    blocks: ``*_compiled_update_*``, ``*_compile_speedup_cpu`` (eager CPU ms / compiled) and
    ``*_compile_s`` (the first two updates, which compile the critic's and the actor's graphs)."""
    parts: bool = True
    """Also the part-by-part blocks (--no-parts: headline only, e.g. for a code version without the
    agent's phase methods, run with PYTHONPATH pointing at it)."""
    ab_steps: int = 0
    """> 0: the same-seed A/B run instead of the timing (see the module docstring)."""
    ab_out: Path = Path("bench/results/update_ab.json")
    """Where the A/B run writes its per-step stats."""
    ab_ref: Path | None = None
    """An earlier A/B file to compare the run with (same --ab-steps, --seed, --obs-dim)."""
    out: Path = Path("bench/results/update.json")
    """Where the final JSON line is also written."""


def filled_replay(obs_dim: int, act_dim: int, n: int, seed: int) -> ReplayBuffer:
    """A replay of the default config holding ``n`` synthetic transitions (30% human rows)."""
    rng = np.random.default_rng(seed)
    rb = ReplayBuffer((obs_dim,), act_dim, ReplayConfig())
    for start in range(0, n, 1000):
        m = min(1000, n - start)
        delta = rng.random(m) < 0.3

        def act(m: int = m) -> np.ndarray:
            return rng.uniform(-1, 1, (m, act_dim)).astype(np.float32)

        obs, a, reward = rng.standard_normal((m, obs_dim), dtype=np.float32), act(), rng.standard_normal(m)
        next_obs = rng.standard_normal((m, obs_dim), dtype=np.float32)
        rb.add(Transition(obs, a, reward.astype(np.float32), next_obs, rng.random(m) < 0.05, np.zeros(m, bool), delta,
                          act(), act() * delta[:, None], rng.random(m).astype(np.float32),
                          rng.random(m).astype(np.float32) * delta))
    return rb


def make_agents(cfg: BenchConfig, compiled: bool = False) -> dict[str, BaseAgent]:
    shape = (cfg.obs_dim,)
    return {"hiril": HiRILAgent(shape, cfg.act_dim, HiRILConfig(seed=cfg.seed, device=cfg.device, compile=compiled)),
            "td3": TD3Agent(shape, cfg.act_dim, TD3Config(seed=cfg.seed, device=cfg.device, compile=compiled))}


class PartTimer:
    """Own (nested parts excluded) wall and thread-CPU seconds per named part."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = defaultdict(float)
        self.wall: dict[str, float] = defaultdict(float)
        self._stack: list[list[float]] = []  # [cpu of nested parts, wall of nested parts]

    def wrap(self, name: str | Callable[..., str], fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kw: Any) -> Any:
            label = name(*args) if callable(name) else name
            self._stack.append([0.0, 0.0])
            c0, w0 = time.thread_time(), time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                dc, dw = time.thread_time() - c0, time.perf_counter() - w0
                nested = self._stack.pop()
                self.cpu[label] += dc - nested[0]
                self.wall[label] += dw - nested[1]
                if self._stack:
                    self._stack[-1][0] += dc
                    self._stack[-1][1] += dw
        return timed


def instrument(agent: BaseAgent, timer: PartTimer) -> Callable[[], None]:
    """Wrap the agent's phase methods (instance attributes); returns the undo."""
    targets: list[tuple[Any, str, str | Callable[..., str]]] = [
        (agent, "_sample", "sample"), (agent, "_target_action", "target_actor"),
        (agent.critic_target, "forward", "target_critic"), (agent, "_critic_step", "critic_forward"),
        (agent, "_write_priorities", "priorities"), (agent, "_actor_step", "actor"),
        (agent, "_soft_updates", "polyak"),
        (agent.critic_opt, "step", "critic_adam"), (agent.actor_opt, "step", "actor_adam"),
    ]
    for obj, attr, name in targets:
        setattr(obj, attr, timer.wrap(name, getattr(obj, attr)))
    grad_step = base._grad_step
    base._grad_step = timer.wrap(lambda opt, *a: "critic_backward" if opt is agent.critic_opt else "actor_backward",
                                 grad_step)

    def undo() -> None:
        for obj, attr, _ in targets:
            delattr(obj, attr)
        base._grad_step = grad_step
    return undo


def time_agents(cfg: BenchConfig, agents: dict[str, BaseAgent], replays: dict[str, ReplayBuffer]) -> dict[str, Any]:
    wall: dict[str, list[float]] = {k: [] for k in agents}
    cpu: dict[str, list[float]] = {k: [] for k in agents}
    parts: dict[str, PartTimer] = {k: PartTimer() for k in agents}
    n_part_updates = {k: 0 for k in agents}
    for blk in range(cfg.blocks + 1):  # block 0 = warm-up
        for name, agent in agents.items():
            rb = replays[name]
            t0, c0 = time.perf_counter(), time.thread_time()
            for _ in range(cfg.steps_per_block):
                agent.update(rb)
            if blk > 0:
                wall[name].append((time.perf_counter() - t0) * 1e3 / cfg.steps_per_block)
                cpu[name].append((time.thread_time() - c0) * 1e3 / cfg.steps_per_block)
            if blk > 0 and cfg.parts and not agent.config.compile:  # a timer inside a compiled graph would break it
                undo = instrument(agent, parts[name])
                t0, c0 = time.perf_counter(), time.thread_time()
                try:
                    for _ in range(cfg.steps_per_block):
                        agent.update(rb)
                finally:
                    undo()
                parts[name].cpu["total"] += time.thread_time() - c0
                parts[name].wall["total"] += time.perf_counter() - t0
                n_part_updates[name] += cfg.steps_per_block
    out: dict[str, Any] = {}
    for name in agents:
        p, n = parts[name], n_part_updates[name]
        own = {k: v * 1e3 / n for k, v in p.cpu.items() if k != "total"}
        if n:
            own["other"] = p.cpu["total"] * 1e3 / n - sum(own.values())
        out[name] = {"wall_ms": statistics.median(wall[name]), "cpu_ms": statistics.median(cpu[name]),
                     "parts_cpu_ms": own}
    return out


def flop_floor(cfg: BenchConfig, agents: dict[str, BaseAgent], replays: dict[str, ReplayBuffer]) -> dict[str, Any]:
    """Matmul FLOPs per update and this machine's matmul rate at the same thread count: how far
    an update is from what its arithmetic alone would take.

    FLOPs are torch's count (torch.utils.flop_counter: matmuls and convolutions, forward and
    backward; elementwise work is not counted), the mean of one critic-only and one
    critic+actor update (policy delay 2). The rate is a 512 x 512 x 512 float32 matmul, best of
    5 x 20: near what one core's BLAS reaches; the layer shapes of an update (batch 128, widths
    <= 256) reach less, so the floor is a lower bound."""
    from torch.utils.flop_counter import FlopCounterMode

    out: dict[str, Any] = {}
    for name, agent in agents.items():
        total = 0
        for _ in range(2):
            counter = FlopCounterMode(display=False)
            with counter:
                agent.update(replays[name])
            total += counter.get_total_flops()
        out[name] = total / 2
    a, b = torch.randn(512, 512, device=cfg.device), torch.randn(512, 512, device=cfg.device)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(20):
            c = a @ b
        c.sum().item()  # waits for an accelerator's queued kernels (a no-op wait on the CPU)
        best = min(best, (time.perf_counter() - t0) / 20)
    out["matmul_gflops"] = 2 * 512**3 / best / 1e9
    return out


def ab_run(cfg: BenchConfig) -> dict[str, Any]:
    """Per-step stats of ab_steps same-seed updates of each agent (compiled ones with --compile);
    compared with ab_ref if given."""
    rows: dict[str, list[list[float]]] = {}
    for name, agent in make_agents(cfg, cfg.compile).items():
        rb = filled_replay(cfg.obs_dim, cfg.act_dim, 4000, cfg.seed)
        rows[name] = []
        for _ in range(cfg.ab_steps):
            s = agent.update(rb)
            rows[name].append([s.critic_loss, s.td_abs_mean, s.priority_mean, s.critic_grad_norm, s.is_weight_mean,
                               s.actor_loss or 0.0])
    cfg.ab_out.parent.mkdir(parents=True, exist_ok=True)
    cfg.ab_out.write_text(json.dumps({"columns": AB_COLUMNS, "rows": rows}) + "\n")
    result: dict[str, Any] = {"ab_steps": cfg.ab_steps, "seed": cfg.seed, "threads": cfg.threads,
                              "device": cfg.device}
    if cfg.ab_ref is not None:
        ref = json.loads(cfg.ab_ref.read_text())["rows"]
        for name, r in rows.items():
            a, b = np.asarray(r), np.asarray(ref[name])
            if a.shape != b.shape:
                raise SystemExit(f"--ab-ref {cfg.ab_ref} has {b.shape} stats for {name}, this run {a.shape}: "
                                 "use the same --ab-steps")
            rel = np.abs(a - b) / np.maximum(np.abs(b), 1e-12)
            result[f"{name}_bitwise_equal"] = bool(np.array_equal(a, b))
            result[f"{name}_max_rel_diff"] = {c: float(rel[:, i].max()) for i, c in enumerate(AB_COLUMNS)}
            first = np.flatnonzero(rel.max(axis=1) > 0)
            result[f"{name}_first_differing_step"] = int(first[0]) if first.size else None
    return result


def main(cfg: BenchConfig) -> dict[str, Any]:
    try:
        require_device(cfg.device)
    except ValueError as e:
        raise SystemExit(f"bench/update.py: {e}") from None
    torch.set_num_threads(cfg.threads)
    if cfg.ab_steps > 0:
        result = ab_run(cfg)
    else:
        load = os.getloadavg()[0]
        agents = make_agents(cfg)
        replays = {k: filled_replay(cfg.obs_dim, cfg.act_dim, ReplayConfig().capacity, cfg.seed) for k in agents}
        compile_s: dict[str, float] = {}
        if cfg.compile:  # compiled twins, timed in the same alternating blocks as the eager agents
            for name, agent in make_agents(cfg, compiled=True).items():
                replays[name + "_compiled"] = filled_replay(cfg.obs_dim, cfg.act_dim, ReplayConfig().capacity, cfg.seed)
                t0 = time.perf_counter()
                agent.update(replays[name + "_compiled"])
                agent.update(replays[name + "_compiled"])  # the second compiles the actor's graph
                compile_s[name] = time.perf_counter() - t0
                agents[name + "_compiled"] = agent
        res = time_agents(cfg, agents, replays)
        flops = flop_floor(cfg, {k: agents[k] for k in ("hiril", "td3")}, replays)
        print(f"load average (1 min) at start: {load:.2f} on {os.cpu_count()} CPUs, {cfg.threads} torch threads, "
              f"device {cfg.device}")
        for name, r in res.items():
            print(f"{name:6s} update {r['wall_ms']:7.3f} ms wall, {r['cpu_ms']:7.3f} ms CPU (median of {cfg.blocks} "
                  f"blocks of {cfg.steps_per_block}); parts, CPU ms per update:")
            print("       " + "  ".join(f"{k} {v:.3f}" for k, v in r["parts_cpu_ms"].items()))
        h, t = res["hiril"], res["td3"]
        result = {"hiril_update_ms": round(h["wall_ms"], 3), "td3_update_ms": round(t["wall_ms"], 3),
                  "hiril_update_cpu_ms": round(h["cpu_ms"], 3), "td3_update_cpu_ms": round(t["cpu_ms"], 3),
                  "update_cost_ratio_cpu": round(h["cpu_ms"] / t["cpu_ms"], 3),
                  "hiril_parts_cpu_ms": {k: round(v, 3) for k, v in h["parts_cpu_ms"].items()},
                  "td3_parts_cpu_ms": {k: round(v, 3) for k, v in t["parts_cpu_ms"].items()},
                  "hiril_updates_per_s": round(1e3 / h["wall_ms"], 1),
                  "td3_updates_per_s": round(1e3 / t["wall_ms"], 1),
                  "load_avg_1min": round(load, 2), "threads": cfg.threads, "device": cfg.device,
                  "batch": HiRILConfig().batch_size, "matmul_gflops": round(flops["matmul_gflops"], 1)}
        for name, secs in compile_s.items():
            e, c = res[name], res[name + "_compiled"]
            result.update({f"{name}_compiled_update_ms": round(c["wall_ms"], 3),
                           f"{name}_compiled_update_cpu_ms": round(c["cpu_ms"], 3),
                           f"{name}_compile_speedup_cpu": round(e["cpu_ms"] / c["cpu_ms"], 3),
                           f"{name}_compile_s": round(secs, 1)})
            print(f"{name:6s} compiled: {c['cpu_ms']:.3f} ms CPU against eager {e['cpu_ms']:.3f} "
                  f"({e['cpu_ms'] / c['cpu_ms']:.2f}x), compiled in {secs:.1f} s")
        for name in ("hiril", "td3"):  # the arithmetic's share of an update
            r = res[name]
            floor_ms = flops[name] / (flops["matmul_gflops"] * 1e9) * 1e3
            result[f"{name}_mflop_per_update"] = round(flops[name] / 1e6, 2)
            result[f"{name}_achieved_gflops"] = round(flops[name] / (r["cpu_ms"] * 1e-3) / 1e9, 1)
            result[f"{name}_flop_floor_ms"] = round(floor_ms, 3)
            print(f"{name:6s} {flops[name] / 1e6:.1f} MFLOP (matmuls) per update: {floor_ms:.2f} ms at this machine's "
                  f"{flops['matmul_gflops']:.1f} GFLOP/s matmul rate; the update runs at "
                  f"{result[f'{name}_achieved_gflops']:.1f} GFLOP/s")
    line = json.dumps(result)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    cfg.out.write_text(line + "\n")
    print(line)
    return result


if __name__ == "__main__":
    main(tyro.cli(BenchConfig))
