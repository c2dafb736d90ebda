"""Training throughput of the two runtimes side by side: embedded hiril.train vs the stack (hiril.up).

    python bench/runtimes.py [--seconds 90] [--workers 2] [--stations 2]

Both train HiRIL with the library defaults (budget threshold, minimum hold, one update per env
step) on S0 with the simulated expert, one after the other on this machine. Each is measured over
a window that starts once learning has begun (after learning_starts and a warm-up), from its own
logs: env steps/s, updates/s and the update-to-data ratio of the window. The distributed side
runs the learner, the gate, ``--workers`` simulator workers and ``--stations`` simulated stations
as processes (2 cores here: they share them). Ends with ONE JSON line:
``embedded_steps_per_s``, ``distributed_steps_per_s``, ``distributed_vs_embedded`` (ratio of
env steps/s), ``embedded_utd``, ``distributed_utd`` (updates per env step in the window), and
``distributed_updates_per_s``.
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


def embedded(seconds: float, warmup_s: float, root: Path) -> dict[str, float]:
    from hiril.train.loop import TrainConfig, Trainer

    tr = Trainer(TrainConfig(seed=0, episodes=10**6, eval_every=0, threads=1, progress=False, run_dir=root / "emb"))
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


def distributed(seconds: float, warmup_s: float, workers: int, stations: int, root: Path) -> dict[str, float]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run_dir = root / "dist"
    cmd = [sys.executable, "-m", "hiril.up", "--workers", str(workers), "--operators", str(stations),
           "--seconds", str(seconds + warmup_s), "--listen", f"tcp/127.0.0.1:{port}", "--run", "benchrt",
           "--run-dir", str(run_dir), "--eval-every", "0", "--log-level", "WARNING"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=seconds + warmup_s + 300)
    rows = [json.loads(x) for x in (run_dir / "train_stats.jsonl").read_text().splitlines() if x.strip()]
    rows = [r for r in rows if r.get("train/updates", 0) > 0]
    start = rows[0]["t"] + warmup_s
    window = [r for r in rows if r["t"] >= start]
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
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        emb = embedded(args.seconds, args.warmup, Path(tmp))
        dist = distributed(args.seconds, args.warmup, args.workers, args.stations, Path(tmp))
    for name, r in (("embedded", emb), (f"distributed ({args.workers} workers)", dist)):
        print(f"{name:28s} {r['steps_per_s']:7.1f} env steps/s  {r['updates_per_s']:7.1f} updates/s  "
              f"UTD {r['utd']:.3f}")
    print(json.dumps({"embedded_steps_per_s": round(emb["steps_per_s"], 1),
                      "distributed_steps_per_s": round(dist["steps_per_s"], 1),
                      "distributed_vs_embedded": round(dist["steps_per_s"] / emb["steps_per_s"], 3),
                      "embedded_utd": round(emb["utd"], 3), "distributed_utd": round(dist["utd"], 3),
                      "distributed_updates_per_s": round(dist["updates_per_s"], 1), "workers": args.workers}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
