"""Embedded training throughput: env step + gate (act, DU) + one update per step, hiril vs td3,
and the peer a new user would reach for: Stable-Baselines3's TD3 on the same env.

    python bench/train.py [--steps 600] [--warmup 200] [--threads 2] [--scenario 0] [--no-sb3] [--compile]

Our algorithms run the real Trainer loop on the same scenario and seed, one after the other in
this process (each run's env is closed before the next, so every one drives libsumo), after
``warmup`` steps of which the second half already updates (learning_starts = warmup / 2). Then
SB3's TD3 (``pip install -e '.[dev]'``: stable-baselines3) trains on ``hiril/Drive-S<N>-v0``
through its gym id with the paper's sizes (Table A1: FC 256-128-64 for actor and critic,
batch 128, gamma 0.95, policy delay 2, replay 38,400; one learning rate, SB3 has no second),
one gradient step per env step, the same warm-up, timed over the same number of steps.
Rounds (``--rounds``, default 1) repeat the three in turn, the order reversed every other round,
and each figure is the median over rounds.

Ends with ONE JSON line: hiril_steps_per_s, td3_steps_per_s, cost_ratio (td3 / hiril
throughput, i.e. HiRIL's cost per step relative to TD3's; the paper's Table A3: 1.07),
sb3_td3_steps_per_s, hiril_vs_sb3_td3 and td3_vs_sb3_td3 (steps/s ratios to SB3's TD3); with
``--compile`` also hiril and td3 with a torch.compile'd update (``hiril.train --compile``):
``*_compiled_steps_per_s``, ``*_compiled_vs_eager``, ``*_compiled_vs_sb3_td3``.
Targets on the 2-core reference machine (issue 23): hiril >= 50 steps/s, cost_ratio <= 1.5,
hiril_vs_sb3_td3 >= 1.0, td3_vs_sb3_td3 >= 1.3.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from hiril.agents.options import LearnConfig
from hiril.gate.intervention import InterventionConfig
from hiril.train.loop import TrainConfig, Trainer


def measure(algo: str, args, root: Path, compiled: bool = False) -> dict[str, float]:
    cfg = TrainConfig(algo=algo, scenario=args.scenario, seed=0, episodes=10_000, max_steps=args.warmup,
                      learn=LearnConfig(learning_starts=args.warmup // 2, compile=compiled),
                      run_dir=root / (algo + ("_compiled" if compiled else "")), progress=False,
                      threads=args.threads, checkpoint_every=10_000, eval_every=0,
                      intervention=InterventionConfig(tau_risk=args.tau_risk))
    tr = Trainer(cfg)
    try:
        tr.run()  # warm-up: fills the replay and starts updating
        tr.config = TrainConfig(**{**cfg.__dict__, "max_steps": args.warmup + args.steps})
        t0, s0 = time.perf_counter(), tr.total_steps
        tr.run()
        dt = time.perf_counter() - t0
        steps = tr.total_steps - s0
        human = sum(m.human_steps for m in tr.history)
        return {"steps_per_s": steps / dt, "steps": steps, "seconds": dt,
                "human_fraction": human / max(1, tr.total_steps)}
    finally:
        tr.close()


def measure_sb3(args) -> dict[str, float]:
    """SB3's TD3 on the registered env, the paper's sizes, timed after the same warm-up."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    import hiril.env  # noqa: F401 - registers hiril/Drive-S*-v0
    from hiril.agents.base import AgentConfig
    from hiril.replay.buffer import ReplayConfig

    torch.set_num_threads(args.threads)
    a, spec = AgentConfig(), f"hiril/Drive-S{args.scenario}-v0"
    env = gym.make(spec)
    try:
        n = env.action_space.shape[0]
        model = TD3("MlpPolicy", env, learning_rate=a.critic_lr, buffer_size=ReplayConfig().capacity,
                    learning_starts=args.warmup // 2, batch_size=a.batch_size, tau=a.target_tau, gamma=a.gamma,
                    train_freq=1, gradient_steps=1, policy_delay=a.policy_delay,
                    target_policy_noise=a.target_noise, target_noise_clip=a.target_noise_clip,
                    action_noise=NormalActionNoise(np.zeros(n), a.expl_end * np.ones(n)),
                    policy_kwargs={"net_arch": {"pi": list(a.hidden), "qf": list(a.hidden)}},
                    seed=0, device="cpu", verbose=0)
        model.learn(total_timesteps=args.warmup)
        t0 = time.perf_counter()
        model.learn(total_timesteps=args.steps, reset_num_timesteps=False)
        dt = time.perf_counter() - t0
        return {"steps_per_s": args.steps / dt, "steps": args.steps, "seconds": dt, "human_fraction": 0.0}
    finally:
        env.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scenario", default="0")
    ap.add_argument("--tau-risk", type=float, default=InterventionConfig.tau_risk,
                    help="the takeover threshold's start (default: hiril.train's)")
    ap.add_argument("--rounds", type=int, default=1, help="repeat all in turn; medians are reported")
    ap.add_argument("--no-sb3", dest="sb3", action="store_false", help="leave SB3's TD3 out")
    ap.add_argument("--compile", action="store_true",
                    help="also hiril and td3 with a torch.compile'd update (--compile of hiril.train; the compile "
                         "falls in the warm-up): hiril_compiled_*, td3_compiled_*")
    args = ap.parse_args()
    if args.sb3:
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            ap.error("SB3's TD3 needs stable-baselines3 (pip install -e '.[dev]'), or pass --no-sb3")
    names = ["hiril", "td3", *(["hiril_compiled", "td3_compiled"] if args.compile else []),
             *(["sb3_td3"] if args.sb3 else [])]
    runs: dict[str, list[dict[str, float]]] = {n: [] for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(max(1, args.rounds)):
            for name in (names if r % 2 == 0 else names[::-1]):  # drift of the machine's load hits all alike
                res = measure_sb3(args) if name == "sb3_td3" else measure(
                    name.removesuffix("_compiled"), args, Path(tmp) / f"r{r}", name.endswith("_compiled"))
                runs[name].append(res)
                print(f"round {r} {name:8s} {res['steps_per_s']:8.1f} steps/s  ({res['steps']} steps in "
                      f"{res['seconds']:.1f} s, human fraction {res['human_fraction']:.2f})", flush=True)
    rate = {n: statistics.median(x["steps_per_s"] for x in v) for n, v in runs.items()}
    out = {"hiril_steps_per_s": round(rate["hiril"], 1), "td3_steps_per_s": round(rate["td3"], 1),
           "cost_ratio": round(rate["td3"] / rate["hiril"], 3)}
    if args.sb3:
        out |= {"sb3_td3_steps_per_s": round(rate["sb3_td3"], 1),
                "hiril_vs_sb3_td3": round(rate["hiril"] / rate["sb3_td3"], 3),
                "td3_vs_sb3_td3": round(rate["td3"] / rate["sb3_td3"], 3)}
    for n in ("hiril", "td3"):
        if args.compile:
            out[f"{n}_compiled_steps_per_s"] = round(rate[f"{n}_compiled"], 1)
            out[f"{n}_compiled_vs_eager"] = round(rate[f"{n}_compiled"] / rate[n], 3)
            if args.sb3:
                out[f"{n}_compiled_vs_sb3_td3"] = round(rate[f"{n}_compiled"] / rate["sb3_td3"], 3)
    out |= {"threads": args.threads, "rounds": max(1, args.rounds)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
