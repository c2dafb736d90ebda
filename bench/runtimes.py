"""Training throughput of the two runtimes side by side: embedded hiril.train vs the stack (hiril.up).

    python bench/runtimes.py [--seconds 90] [--workers 2] [--stations 2] [--compile] [--sb3-steps 2000]

Both train HiRIL with the library defaults (budget threshold, minimum hold, one update per env
step) on S0 with the simulated expert, one after the other on this machine. Each is measured over
a window that starts once learning has begun (after learning_starts and a warm-up), from its own
logs: env steps/s, updates/s and the update-to-data ratio of the window. The distributed side
runs the learner, the gate, ``--workers`` simulator workers and ``--stations`` simulated stations
as processes (2 cores here: they share them). Ends with ONE JSON line:
``embedded_steps_per_s``, ``distributed_steps_per_s``, ``distributed_vs_embedded`` (ratio of
env steps/s), ``embedded_utd``, ``distributed_utd`` (updates per env step in the window), and
``distributed_updates_per_s``. ``--compile`` gives both learners a torch.compile'd update
(``hiril.train --compile``, ``hiril.up --compile``: the learner alone); the compile falls in the
warm-up. ``--sb3-steps N`` (> 0) also times Stable-Baselines3's TD3 on the same env, one thread, in
the same run (bench/train.py's peer, ``pip install -e '.[dev]'``), and adds
``sb3_td3_steps_per_s``, ``embedded_vs_sb3_td3`` and ``distributed_vs_sb3_td3`` (issue 23's
target for the distributed runtime at UTD 1: 2.0).
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STARTUP_S = 30.0
"""Added to the stack's --seconds: its processes' start and the steps before learning_starts."""
COMPILE_S = 60.0
"""And with --compile: the learner's first update compiles (~30 s cold on the 2-core machine)."""


def embedded(seconds: float, warmup_s: float, root: Path, compiled: bool = False) -> dict[str, float]:
    from hiril.agents.options import LearnConfig
    from hiril.train.loop import TrainConfig, Trainer

    tr = Trainer(TrainConfig(seed=0, episodes=10**6, eval_every=0, threads=1, progress=False, run_dir=root / "emb",
                             learn=LearnConfig(compile=compiled)))
    try:
        t_end_warm = time.perf_counter() + warmup_s
        while tr.total_steps < tr.config.learn.learning_starts or time.perf_counter() < t_end_warm:
            tr.run_episode()
        s0, u0, t0 = tr.total_steps, tr.agent.n_updates, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            tr.run_episode()
        dt = time.perf_counter() - t0
        steps, updates = tr.total_steps - s0, tr.agent.n_updates - u0
        return {"steps_per_s": steps / dt, "updates_per_s": updates / dt, "utd": updates / max(1, steps)}
    finally:
        tr.close()


def distributed(seconds: float, warmup_s: float, workers: int, stations: int, root: Path,
                compiled: bool = False) -> dict[str, float]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run_dir = root / "dist"
    # hiril.up --seconds counts from the start: add the time before learning starts (and the compile)
    total_s = seconds + warmup_s + (STARTUP_S + COMPILE_S if compiled else STARTUP_S)
    cmd = [sys.executable, "-m", "hiril.up", "--workers", str(workers), "--operators", str(stations),
           "--seconds", str(total_s), "--listen", f"tcp/127.0.0.1:{port}", "--run", "benchrt",
           "--run-dir", str(run_dir), "--eval-every", "0", "--log-level", "WARNING",
           *(["--compile"] if compiled else [])]
    subprocess.run(cmd, check=True, capture_output=True, timeout=total_s + 300)
    rows = [json.loads(x) for x in (run_dir / "train_stats.jsonl").read_text().splitlines() if x.strip()]
    rows = [r for r in rows if r.get("train/updates", 0) > 0]
    start = rows[0]["t"] + warmup_s
    window = [r for r in rows if r["t"] >= start]
    if len(window) < 2:
        raise SystemExit(f"the stack logged {len(window)} train_stats rows after learning started and the "
                         f"{warmup_s:.0f} s warm-up (of {len(rows)} with updates): raise --seconds")
    a, b = window[0], window[-1]
    dt = b["t"] - a["t"]
    steps = b["learner/received"] - a["learner/received"]
    updates = b["train/updates"] - a["train/updates"]
    return {"steps_per_s": steps / dt, "updates_per_s": updates / dt, "utd": updates / max(1, steps)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=90.0, help="measured window per runtime (s)")
    ap.add_argument("--warmup", type=float, default=20.0, help="after learning starts, before the window (s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stations", type=int, default=2)
    ap.add_argument("--compile", action="store_true",
                    help="a torch.compile'd update in both learners (hiril.train / hiril.up --compile)")
    ap.add_argument("--sb3-steps", type=int, default=0,
                    help="> 0: also time SB3's TD3 on the same env for this many steps (one thread)")
    args = ap.parse_args()
    if args.compile:
        from hiril.agents.base import require_compiler

        require_compiler("cpu")
    if args.sb3_steps > 0:
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            ap.error("--sb3-steps needs stable-baselines3 (pip install -e '.[dev]')")
    with tempfile.TemporaryDirectory() as tmp:
        emb = embedded(args.seconds, args.warmup, Path(tmp), args.compile)
        dist = distributed(args.seconds, args.warmup, args.workers, args.stations, Path(tmp), args.compile)
    rows = [("embedded", emb), (f"distributed ({args.workers} workers)", dist)]
    sb3 = None
    if args.sb3_steps > 0:
        from types import SimpleNamespace

        from train import measure_sb3  # bench/train.py, beside this script

        sb3 = measure_sb3(SimpleNamespace(threads=1, scenario="0", warmup=200, steps=args.sb3_steps))
        sb3 |= {"updates_per_s": sb3["steps_per_s"], "utd": 1.0}
        rows.append(("SB3's TD3 (embedded)", sb3))
    for name, r in rows:
        print(f"{name:28s} {r['steps_per_s']:7.1f} env steps/s  {r['updates_per_s']:7.1f} updates/s  "
              f"UTD {r['utd']:.3f}")
    out = {"embedded_steps_per_s": round(emb["steps_per_s"], 1),
           "distributed_steps_per_s": round(dist["steps_per_s"], 1),
           "distributed_vs_embedded": round(dist["steps_per_s"] / emb["steps_per_s"], 3),
           "embedded_utd": round(emb["utd"], 3), "distributed_utd": round(dist["utd"], 3),
           "distributed_updates_per_s": round(dist["updates_per_s"], 1), "workers": args.workers,
           "compile": args.compile}
    if sb3 is not None:
        out |= {"sb3_td3_steps_per_s": round(sb3["steps_per_s"], 1),
                "embedded_vs_sb3_td3": round(emb["steps_per_s"] / sb3["steps_per_s"], 3),
                "distributed_vs_sb3_td3": round(dist["steps_per_s"] / sb3["steps_per_s"], 3)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
