"""Embedded training throughput: env step + gate (act, DU) + one update per step, hiril vs td3.

    python bench/train.py [--steps 600] [--warmup 200] [--threads 2] [--scenario 0]

Both algorithms run the real Trainer loop on the same scenario and seed, one after the
other in this process (one libsumo env at a time), after ``warmup`` steps of learning_starts.
Ends with ONE JSON line: hiril_steps_per_s, td3_steps_per_s, cost_ratio (td3 / hiril
throughput, i.e. HiRIL's cost per step relative to TD3's; the paper's Table A3: 1.07).
Targets on the 2-core reference machine: hiril >= 50 steps/s, cost_ratio <= 1.5.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from hiril.agents.options import LearnConfig
from hiril.gate.intervention import InterventionConfig
from hiril.train.loop import TrainConfig, Trainer


def measure(algo: str, args, root: Path) -> dict[str, float]:
    cfg = TrainConfig(algo=algo, scenario=args.scenario, seed=0, episodes=10_000, max_steps=args.warmup,
                      learn=LearnConfig(learning_starts=args.warmup // 2), run_dir=root / algo, progress=False,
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scenario", default="0")
    ap.add_argument("--tau-risk", type=float, default=InterventionConfig.tau_risk,
                    help="the takeover threshold's start (default: hiril.train's)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        res = {algo: measure(algo, args, Path(tmp)) for algo in ("hiril", "td3")}
    for algo, r in res.items():
        print(f"{algo:6s} {r['steps_per_s']:8.1f} steps/s  ({r['steps']} steps in {r['seconds']:.1f} s, "
              f"human fraction {r['human_fraction']:.2f})")
    out = {"hiril_steps_per_s": round(res["hiril"]["steps_per_s"], 1),
           "td3_steps_per_s": round(res["td3"]["steps_per_s"], 1),
           "cost_ratio": round(res["td3"]["steps_per_s"] / res["hiril"]["steps_per_s"], 3), "threads": args.threads}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
