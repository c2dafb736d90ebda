"""How far one gate and one learner scale, measured without SUMO in the loop (issue 17, part 3).

    python bench/scale.py [--workers 1 8 32 64] [--rates 0 50] [--gates 1 4] [--seconds 4]
                          [--zenoh-mode client|peer] [--no-learner] [--out bench/results/scale.json] [--quick]

One real Zenoh router (``python -m hiril.router``, as the stack tests start it); the gate and the
learner are the real services (``python -m hiril.gate``, ``python -m hiril.learner``); the load is
this process (bench/scale_load.py):

  gate     N synthetic sim workers, each its own Zenoh session with its liveliness token
           (alive/sim/<id>), publishing StepObs (sim/<id>/obs: real kinematic observations and the
           real step-0 scene with its road, recorded once from DriveEnv at start) and answering the
           gate's ActionCmds as hiril.sim does: a command for its step -> the next StepObs (echoing
           ``seq``), a reset -> step 0 of the given episode, an unanswered StepObs re-published every
           0.5 s; an episode ends (truncated) after --episode-steps. --rates: each worker's steps/s
           (0 = as fast as the lockstep allows: the next StepObs goes out as soon as its command is
           in, which saturates the gate). The gate has --threshold fixed --tau-risk 1e9 (no
           takeovers: the RL path, which nearly every step takes; the takeover hand-off is
           bench/transport.py's) and --hold-mb 0, and a sink in this process takes its transitions.
           Per N: decisions/s (ActionCmds that answered a step, counted by the workers), decision
           latency p50/p99 (a worker's StepObs out -> its ActionCmd in), rows per batched a_RL+DU call
           (the gate's gate/batched_rows / gate/batches), the gate's own call and turnaround times.
  learner  G synthetic gates (alive/gate/<id>), each shipping one Transition per worker of its
           --gate-workers per pass, in (episode, step) order, built from the same observations, 10%
           of the steps human-labelled as a takeover would leave them. As the gate's shipper: nothing
           goes out until a learner's token has been up --hold-grace-s; while the learner's
           LearnerProgress says ``limit`` (its updates are behind by more than --utd-slack) or
           ``done``, nothing goes out. In place of the workers' pace, at most --window transitions
           are ahead of the learner's acknowledged count (LearnerProgress.received: logged), which
           keeps its 65,536-sample subscriber queue from overflowing. Two learners: --no-train
           (transitions/s ingested: decoded, logged, added to replay, episodes recorded) and training
           at the default update-to-data ratio 1 (updates/s while ingesting), measured once its rate
           limiter has held the gates (from then on it always owes updates: update-bound). Each phase
           ends by waiting until the learner has logged everything sent (``lost`` must be 0).

Every figure is measured over --seconds after --warmup; every wait is bounded; every process this
script starts is stopped at the end (SIGTERM, then SIGKILL). Beside each wall-clock rate goes what the
service's process used of a CPU meanwhile (/proc/<pid>/stat) and the rate per CPU-second it used: on a
machine shared with other work, the wall-clock rates follow the share of a core the service got, the
per-CPU-second figures much less (what one core given to it alone would do, roughly).

Ends with ONE JSON line (also written to --out): ``gate_decisions_per_s`` and ``gate_decide_p99_ms``
(worker count -> figure, the first of --rates), ``learner_ingest_per_s`` and
``learner_updates_per_s_ingesting`` (gate count -> figure), the same per CPU-second
(``gate_decisions_per_cpu_s``, ``learner_ingest_per_cpu_s``, ``learner_updates_per_cpu_s``), the
details under ``gate`` and ``learner``. The gate-side percentiles in the details (``gate_call_ms_*``,
``gate_turnaround_ms_*``) are the gate's own, over its latest 2,000 samples, which at low rates
reach back into earlier phases; the decision latency (``decide_*``) is the workers', per window.
--quick: small counts and short windows (the test's setting).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scale_load import RUN, Canned, Gates, Observer, Workers, cpu_s, free_port, percentiles  # noqa: E402

from hiril.router import start_router  # noqa: E402
from hiril.up import procs  # noqa: E402


def gate_phase(endpoint: str, mode: str, obs: Observer, canned: Canned, n: int, rate: float, pid: int,
               router_pid: int, args: Any) -> dict:
    ids = [f"r{int(rate)}n{n}-w{i}" for i in range(n)]
    ws = Workers(endpoint, mode, ids, canned, rate, args.episode_steps, obs.gates)
    try:
        time.sleep(args.hold_grace_s)  # the gate sees their tokens first (else: unknown_sender, then a re-publish)
        ws.start()
        deadline = time.perf_counter() + args.start_timeout_s
        while len({d[1] for d in ws.decisions}) < n:  # every worker answered once: the gate has them all
            if time.perf_counter() > deadline:
                raise RuntimeError(f"{n - len({d[1] for d in ws.decisions})} of {n} synthetic workers got no "
                                   f"decision within {args.start_timeout_s} s; is the gate up? (see its log)")
            ws.run_until(time.perf_counter() + 0.05)
        ws.run_until(time.perf_counter() + args.warmup)

        def serve(dt: float) -> None:
            ws.run_until(time.perf_counter() + dt)

        t0_m, m0 = obs.fresh("gate-0", serve)
        tr0, c0, t0 = obs.transitions, (cpu_s(pid), time.process_time(), cpu_s(router_pid)), time.perf_counter()
        ws.run_until(t0 + args.seconds)
        t1 = time.perf_counter()
        tr1, c1 = obs.transitions, (cpu_s(pid), time.process_time(), cpu_s(router_pid))
        t1_m, m1 = obs.fresh("gate-0", serve)
        window = [d for d in ws.decisions if t0 <= d[0] < t1]
        per_worker = np.bincount([d[1] for d in window], minlength=n)
        p50, p99 = percentiles([d[2] for d in window])
        batches = m1.get("gate/batches", 0) - m0.get("gate/batches", 0)
        rows = m1.get("gate/batched_rows", 0) - m0.get("gate/batched_rows", 0)
        return {
            "workers": n, "rate_per_worker": rate, "offered_per_s": n * rate if rate > 0 else None,
            "decisions_per_s": len(window) / (t1 - t0), "decide_p50_ms": p50, "decide_p99_ms": p99,
            "gate_cpu_share": (c1[0] - c0[0]) / (t1 - t0),  # of one core
            "decisions_per_gate_cpu_s": len(window) / max(1e-9, c1[0] - c0[0]),
            "load_cpu_share": (c1[1] - c0[1]) / (t1 - t0),  # this process: the synthetic workers
            "router_cpu_share": (c1[2] - c0[2]) / (t1 - t0),
            "decisions_min_per_worker": int(per_worker.min()), "decisions_max_per_worker": int(per_worker.max()),
            "workers_answered": int(len({d[1] for d in ws.decisions})),
            "batch_rows_mean": rows / batches if batches else float("nan"),
            "gate_batches_per_s": batches / max(1e-9, t1_m - t0_m),
            "gate_call_ms_p50": m1.get("gate/decide_ms_p50"), "gate_call_ms_p99": m1.get("gate/decide_ms_p99"),
            "gate_turnaround_ms_p50": m1.get("gate/turnaround_ms_p50"),
            "gate_turnaround_ms_p99": m1.get("gate/turnaround_ms_p99"),
            "gate_rejected_in_window": {k.rsplit("/", 1)[-1]: v - m0.get(k, 0.0) for k, v in m1.items()
                                        if k.startswith("transport/rejected/") and v > m0.get(k, 0.0)},
            "gate_rejected_total": m1.get("transport/rejected/total", 0.0),
            "transitions_per_s": (tr1 - tr0) / (t1 - t0), "resets": ws.resets,
        }
    finally:
        ws.close()
        time.sleep(0.3)  # the gate sees their tokens go before the next phase's workers come


def learner_phase(endpoint: str, mode: str, obs: Observer, canned: Canned, lid: str, tally: dict[str, int],
                  g: int, window: int, train: bool, pid: int, args: Any) -> dict:
    gs = Gates(endpoint, mode, f"{lid[:1]}{g}", g, args.gate_workers, canned, args.episode_steps, seed=g)
    try:
        time.sleep(args.hold_grace_s)  # the learner sees the new gates' tokens (it drops unknown senders)
        held_s, limited = 0.0, False

        def ship_until(t_end: float) -> None:
            nonlocal held_s, limited
            while time.perf_counter() < t_end:
                obs.pump()
                p = obs.progress
                limited = limited or (p is not None and p.sender == lid and p.limit)
                if lid not in obs.learners or p is None or p.sender != lid or p.limit or p.done:
                    t = time.perf_counter()
                    time.sleep(0.001)  # hold, as the gate does: no learner, or it asks to wait
                    held_s += time.perf_counter() - t
                    continue
                for j in range(g):
                    if tally["sent"] - p.received >= window:
                        time.sleep(0.0005)
                        break
                    tally["sent"] += gs.ship(j)

        deadline = time.perf_counter() + args.start_timeout_s
        # The learner builds its agent on the first transition. Training, it is measured once its rate
        # limiter has held the gates: from then on updates are owed all the time (update-bound).
        while True:
            ship_until(time.perf_counter() + 0.1)
            v = obs.latest(lid)[1]
            if v.get("learner/received", 0) > 0 and (not train or (v.get("train/updates", 0) > 0 and limited)):
                break
            if time.perf_counter() > deadline:
                raise RuntimeError(f"{lid} logged or learned nothing within {args.start_timeout_s} s: {v}")
        ship_until(time.perf_counter() + args.warmup)
        def ship(dt: float) -> None:
            ship_until(time.perf_counter() + dt)

        t0_m, m0 = obs.fresh(lid, ship)
        s0, held0, c0 = tally["sent"], held_s, cpu_s(pid)
        t0 = time.perf_counter()
        ship_until(t0 + args.seconds)
        t1, c1 = time.perf_counter(), cpu_s(pid)
        sent_window = tally["sent"] - s0
        t1_m, m1 = obs.fresh(lid, ship)
        dt = max(1e-9, t1_m - t0_m)
        ingested = m1.get("learner/received", 0) - m0.get("learner/received", 0)
        updates = m1.get("train/updates", 0) - m0.get("train/updates", 0)
        # Everything sent must be logged: wait for the learner's count to catch up (bounded).
        drain_end = time.monotonic() + args.drain_timeout_s
        while time.monotonic() < drain_end:
            obs.pump()
            if obs.progress is not None and obs.progress.sender == lid and obs.progress.received >= tally["sent"]:
                break
            time.sleep(0.02)
        received = obs.progress.received if obs.progress is not None else 0
        _, m2 = obs.fresh(lid)
        return {
            "gates": g, "workers_per_gate": args.gate_workers, "sent": gs.sent,
            "ingest_per_s": ingested / dt, "updates_per_s": updates / dt,
            "learner_cpu_share": (c1 - c0) / (t1 - t0),  # of one core; per CPU-second (the window's):
            "ingest_per_learner_cpu_s": ingested * (t1 - t0) / dt / max(1e-9, c1 - c0),
            "updates_per_learner_cpu_s": updates * (t1 - t0) / dt / max(1e-9, c1 - c0),
            "sent_per_s": sent_window / (t1 - t0), "held_share": (held_s - held0) / (t1 - t0),
            "utd": m1.get("learner/utd"), "replay_size": m1.get("replay/size"),
            "lost": max(0, tally["sent"] - received), "duplicates": m2.get("learner/duplicates", 0.0),
            "rejected": m2.get("transport/rejected/total", 0.0), "episodes": m2.get("learner/episodes", 0.0),
        }
    finally:
        gs.close()


# -- the run ----------------------------------------------------------------------------------


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 8, 32, 64], help="synthetic sim workers per phase")
    ap.add_argument("--rates", type=float, nargs="+", default=[0.0, 50.0],
                    help="steps/s of each worker (0: as fast as the gate answers); the first gives the headline maps")
    ap.add_argument("--gates", type=int, nargs="+", default=[1, 4], help="synthetic gates per learner phase")
    ap.add_argument("--gate-workers", type=int, default=8, help="workers each synthetic gate ships for")
    ap.add_argument("--seconds", type=float, default=4.0, help="measuring window of each phase (s)")
    ap.add_argument("--warmup", type=float, default=1.5, help="load before each window (s)")
    ap.add_argument("--episode-steps", type=int, default=100, help="steps of a synthetic episode")
    ap.add_argument("--window", type=int, default=256,
                    help="transitions ahead of the learner's logged count (--no-train learner; the learner takes "
                         "all that is queued in one pass, so a small window keeps its count moving)")
    ap.add_argument("--train-window", type=int, default=32,
                    help="the same for the training learner (more than the 8 updates of its pass, so its "
                         "rate limiter, --utd-slack 128, is what holds the gates)")
    ap.add_argument("--hold-grace-s", type=float, default=0.5, help="as hiril.gate --hold-grace-s")
    ap.add_argument("--scenario", default="0", help="the DriveEnv the observations are recorded from")
    ap.add_argument("--obs-rows", type=int, default=512, help="observations recorded")
    ap.add_argument("--zenoh-mode", choices=("client", "peer"), default="client",
                    help="every session's mode (client: all through the router, as across machines)")
    ap.add_argument("--start-timeout-s", type=float, default=120.0, help="bound on each start-up (s)")
    ap.add_argument("--drain-timeout-s", type=float, default=60.0, help="bound on the learner catching up (s)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/scale.json"))
    ap.add_argument("--no-learner", action="store_true", help="the gate's phases only (learner maps empty)")
    ap.add_argument("--keep", action="store_true", help="keep the services' logs and run dirs (else removed)")
    ap.add_argument("--quick", action="store_true", help="workers 1 4, rates 0 50, gates 1 2, 1.5 s windows")
    args = ap.parse_args(argv)
    if args.quick:
        args.workers, args.rates, args.gates, args.seconds, args.warmup = [1, 4], [0.0, 50.0], [1, 2], 1.5, 0.5
        args.obs_rows, args.gate_workers = 128, 4
    if min(args.workers) < 1 or min(args.gates) < 1 or min(args.rates) < 0 or args.seconds <= 0:
        ap.error("--workers and --gates must be >= 1, --rates >= 0 and --seconds > 0")
    return args


def rate_key(rate: float) -> str:
    return "unpaced" if rate == 0 else f"{rate:g}_per_s"


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    started_at, load0 = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), os.getloadavg()[0]
    canned = Canned(args.scenario, args.obs_rows)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    logs = Path(tempfile.mkdtemp(prefix="hiril-scale-"))
    common = ["--zenoh", endpoint, "--zenoh-mode", args.zenoh_mode, "--run", RUN, "--metrics-every-s", "0.2",
              "--log-level", "WARNING"]
    router = start_router(endpoint, timeout_s=args.start_timeout_s)
    running: list[procs.ServiceProcess] = []
    obs: Observer | None = None

    def start(name: str, module: str, extra: list[str]) -> procs.ServiceProcess:
        p = procs.start(module, common + extra, timeout_s=args.start_timeout_s, log_path=logs / f"{name}.log")
        running.append(p)
        return p

    def stop(p: procs.ServiceProcess) -> None:
        running.remove(p)
        p.stop(timeout_s=60)

    gate: dict[str, dict[str, dict]] = {}
    learner: dict[str, dict[str, dict]] = {}
    try:
        obs = Observer(endpoint, args.zenoh_mode)
        obs.sink_transitions()
        g = start("gate", "hiril.gate", ["--gate-id", "gate-0", "--threshold", "fixed", "--tau-risk", "1e9",
                                         "--hold-mb", "0"])
        end = time.monotonic() + args.start_timeout_s
        while "gate-0" not in obs.gates:
            if time.monotonic() > end:
                raise RuntimeError("the gate's liveliness token never appeared")
            obs.pump()
            time.sleep(0.02)
        for rate in args.rates:
            for n in args.workers:
                r = gate_phase(endpoint, args.zenoh_mode, obs, canned, n, rate, g.pid, router.proc.pid, args)
                gate.setdefault(rate_key(rate), {})[str(n)] = r
                print(f"gate {rate_key(rate)} {n:3d} workers: {r['decisions_per_s']:8.0f} decisions/s, "
                      f"p50 {r['decide_p50_ms']:.2f} p99 {r['decide_p99_ms']:.2f} ms, "
                      f"{r['batch_rows_mean']:.2f} rows/call", file=sys.stderr, flush=True)
        stop(g)
        learners = [] if args.no_learner else [("no_train", ["--no-train"], args.window),
                                                ("train", [], args.train_window)]
        for mode, extra, window in learners:
            lid = f"learner-{mode.replace('_', '-')}"
            tally = {"sent": 0}
            p = start(lid, "hiril.learner", ["--learner-id", lid, "--run-dir", str(logs / lid), "--no-tensorboard",
                                             "--eval-every", "0", "--checkpoint-every-s", "3600", *extra])
            for n in args.gates:
                r = learner_phase(endpoint, args.zenoh_mode, obs, canned, lid, tally, n, window, mode == "train",
                                  p.pid, args)
                learner.setdefault(mode, {})[str(n)] = r
                print(f"learner {mode} {n} gates: {r['ingest_per_s']:8.0f} transitions/s, "
                      f"{r['updates_per_s']:6.0f} updates/s, lost {r['lost']}", file=sys.stderr, flush=True)
            stop(p)
    except BaseException:
        print(f"bench/scale.py failed; the services' logs are in {logs}", file=sys.stderr)
        args.keep = True
        raise
    finally:
        for p in reversed(running):
            p.stop(timeout_s=60)
        if obs is not None:
            obs.close()
        router.stop()
        if not args.keep:
            shutil.rmtree(logs, ignore_errors=True)
    head = gate[rate_key(args.rates[0])]
    result = {
        "gate_decisions_per_s": {n: r["decisions_per_s"] for n, r in head.items()},
        "gate_decide_p50_ms": {n: r["decide_p50_ms"] for n, r in head.items()},
        "gate_decide_p99_ms": {n: r["decide_p99_ms"] for n, r in head.items()},
        "gate_batch_rows_mean": {n: r["batch_rows_mean"] for n, r in head.items()},
        "gate_decisions_per_cpu_s": {n: r["decisions_per_gate_cpu_s"] for n, r in head.items()},
        "gate_headline_rate": rate_key(args.rates[0]),
        "gate_every_worker_decided": all(r["decisions_min_per_worker"] > 0 and r["workers_answered"] == r["workers"]
                                         for rs in gate.values() for r in rs.values()),
        "learner_ingest_per_s": {n: r["ingest_per_s"] for n, r in learner.get("no_train", {}).items()},
        "learner_updates_per_s_ingesting": {n: r["updates_per_s"] for n, r in learner.get("train", {}).items()},
        "learner_ingest_per_s_training": {n: r["ingest_per_s"] for n, r in learner.get("train", {}).items()},
        "learner_ingest_per_cpu_s": {n: r["ingest_per_learner_cpu_s"] for n, r in learner.get("no_train", {}).items()},
        "learner_updates_per_cpu_s": {n: r["updates_per_learner_cpu_s"] for n, r in learner.get("train", {}).items()},
        "learner_lost": sum(r["lost"] for rs in learner.values() for r in rs.values()),
        "gate": gate, "learner": learner,
        "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "obs_shape": canned.shape, "started": started_at, "cpus": os.cpu_count(),
        "load_1m_start": load0, "load_1m_end": os.getloadavg()[0],
        "command": "python bench/scale.py " + " ".join(sys.argv[1:] if argv is None else argv),
    }
    line = json.dumps(result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(line + "\n")
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
