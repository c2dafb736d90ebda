"""Chaos soak of the distributed stack (issue 18 part 2): random faults, then "was anything lost?".

    python bench/chaos.py [--seconds 600] [--baseline-seconds S] [--seed 0] [--min-gap-s 20] [--max-gap-s 60]
                          [--restart-delay-s 1] [--zenoh-mode peer] [--time-limit-s T] [--work-dir DIR]
                          [--out bench/results/chaos.json]

Two runs of the same stack, one after the other, each on a router of its own on 127.0.0.1: router,
learner, gate (``--hold-dir``, as hiril.up starts it), two sim workers (each with ``--ledger``) and two
simulated expert stations, every service a process started as hiril.up starts them, in peer mode
(hiril.up's and compose's default) unless told ``--zenoh-mode client``:

  undisturbed  ``--baseline-seconds`` (default: ``--seconds``; 0 = skip) with no fault
  soaked       ``--seconds``; every ``--min-gap-s``..``--max-gap-s`` s (seeded by ``--seed``) one
               service drawn at random, the router included, gets SIGKILL, SIGTERM, or SIGSTOP for
               1-3 s then SIGCONT; a killed or stopped one is started again after
               ``--restart-delay-s`` (compose's ``restart: unless-stopped``), the router on the same port

A service that exits by itself is restarted too (and counted). Each run's time is counted from both
workers' first step. At its end the stations and workers are stopped (the gate aborts their open
episodes), then, once the learner has logged what the gate sent, the gate and the learner. Then:
the ledger check (hiril.experiments.ledger with the run's faults), episodes/min (episodes the env
ended, from the ledgers), the longest stall (the largest gap between consecutive transitions in
the learner's log, by the time the gate finished them), how soon both workers stepped again after
each fault, lease revokes by reason (the gate's ``human/revoked/<reason>``, summed over its
restarts) and that ``checkpoints/last.pt`` loads into an agent that acts.

A progress line per fault as it happens; a final JSON line (``faults``, ``lost``, ``duplicated``,
``longest_stall_s``, ``episodes_per_min_ratio`` = soaked / undisturbed, ...), also written to
``--out``. Exits 1 when a step was lost or duplicated, a fault was not recovered from, or the
checkpoint does not load. Not part of the test run (minutes, and it asserts nothing about speed).
"""

from __future__ import annotations

import argparse
import bisect
import datetime as dt
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hiril.router import start_router  # noqa: E402
from hiril.sim.ledger import read_ledger  # noqa: E402
from hiril.transport.codec import Decoder, Rejected  # noqa: E402
from hiril.transport.keys import Keys  # noqa: E402
from hiril.transport.messages import Metrics, Transition, TransitionMessage  # noqa: E402
from hiril.transport.session import Node  # noqa: E402
from hiril.transport.translog import read_records  # noqa: E402
from hiril.up import procs  # noqa: E402

RUN = "chaos"
SIMS = ("sim-0", "sim-1")
STATIONS = ("op-0", "op-1")
TARGETS = ("router", "learner", "gate", *SIMS, *STATIONS)
KINDS = ("kill", "term", "pause")
BANKED = ("human/revoked/", "gate/resent", "gate/held_dropped", "gate/spool_recovered", "learner/duplicates")
"""Counters that start from 0 again in a restarted process: summed over its lives."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def say(t0: float, text: str) -> None:
    print(f"[{time.time() - t0:7.1f} s] {text}", flush=True)


class Service:
    """One restartable process of the stack (RouterProcess or procs.ServiceProcess)."""

    def __init__(self, name: str, start: Callable[[], Any]) -> None:
        self.name, self._start = name, start
        self.handle: Any = None
        self.lives = 0

    def start(self, tries: int = 3) -> None:
        for i in range(tries):
            try:
                self.handle = self._start()
                self.lives += 1
                return
            except RuntimeError as e:  # e.g. the router's port not free yet
                if i == tries - 1:
                    raise
                print(f"  {self.name} did not start ({e}); again in 2 s", flush=True)
                time.sleep(2)

    @property
    def proc(self) -> subprocess.Popen:
        return self.handle.proc

    def alive(self) -> bool:
        return self.handle is not None and self.proc.poll() is None

    def stop(self, timeout_s: float) -> int | None:
        if self.handle is None:
            return None
        return self.handle.stop(timeout_s=timeout_s)


class Counters:
    """The latest Metrics values per sender, with the BANKED counters summed over restarts."""

    def __init__(self) -> None:
        self.last: dict[tuple[str, str], float] = {}
        self.banked: defaultdict[tuple[str, str], float] = defaultdict(float)
        self.t_last: dict[str, int] = {}

    def take(self, m: Metrics) -> None:
        self.t_last[m.sender] = max(self.t_last.get(m.sender, 0), m.t_ns)
        for k, v in m.values.items():
            key = (m.sender, k)
            if k.startswith(BANKED) and v < self.last.get(key, 0.0):
                self.banked[key] += self.last[key]
            self.last[key] = float(v)

    def get(self, sender: str, name: str, default: float = 0.0) -> float:
        key = (sender, name)
        return self.banked[key] + self.last[key] if key in self.last else default

    def with_prefix(self, sender: str, prefix: str) -> dict[str, float]:
        return {k[len(prefix):]: self.get(sender, k) for s, k in self.last if s == sender and k.startswith(prefix)}


class Soak:
    """One run: the stack, its faults, its files under ``root``."""

    def __init__(self, root: Path, args: argparse.Namespace) -> None:
        self.root, self.args = root, args
        self.run_dir, self.logs, self.ledgers = root / "run", root / "logs", root / "ledgers"
        for p in (self.logs, self.ledgers):
            p.mkdir(parents=True, exist_ok=True)
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.faults_path = root / "faults.jsonl"
        self.faults_path.write_text("")
        self.faults: list[dict[str, Any]] = []
        common = ["--zenoh", self.endpoint, "--zenoh-mode", args.zenoh_mode, "--run", RUN, "--metrics-every-s", "0.5",
                  "--log-level", "WARNING"]
        limit = ["--time-limit-s", str(args.time_limit_s)] if args.time_limit_s is not None else []
        argv: dict[str, tuple[str, list[str]]] = {
            "learner": ("hiril.learner", ["--run-dir", str(self.run_dir), "--scenario", "0", "--eval-every", "0"]),
            "gate": ("hiril.gate", ["--hold-dir", str(self.run_dir / "gate")]),
            **{w: ("hiril.sim", ["--worker-id", w, "--scenario", "0", "--seed", w[-1], *limit,
                                 "--ledger", str(self.ledger(w))]) for w in SIMS},
            **{s: ("hiril.operator", ["--station-id", s, "--model", "expert", "--seed", s[-1]]) for s in STATIONS},
        }

        def starter(name: str) -> Callable[[], Any]:
            module, a = argv[name]
            return lambda: procs.start(module, common + a, timeout_s=120, log_path=self.logs / f"{name}.log")

        self.services = {"router": Service("router", lambda: start_router(self.endpoint, timeout_s=30)),
                         **{n: Service(n, starter(n)) for n in argv}}
        self.counters = Counters()
        self.node: Node | None = None
        self._mq: Any = None
        self._dec = Decoder(Metrics)
        self.t0 = time.time()

    def ledger(self, worker: str) -> Path:
        return self.ledgers / f"{worker}.ledger"

    # -- running -------------------------------------------------------------------------
    def start(self) -> None:
        for s in self.services.values():
            s.start()
        self.node = Node.connect(self.endpoint, Keys(RUN), "station", "chaos-observer")
        self._mq = self.node.subscribe(self.node.keys.metrics_all, capacity=65536)

    def pump(self) -> None:
        for it in self._mq.drain():
            m = self._dec.decode(it.payload)
            if not isinstance(m, Rejected):
                self.counters.take(m)

    def last_step(self, worker: str) -> float:
        """Ledger time of the worker's latest step (0 when none)."""
        t = 0.0
        path = self.ledger(worker)
        if path.exists():
            with open(path, "rb") as fh:
                fh.seek(max(0, path.stat().st_size - 4096))
                for line in fh.read().splitlines():
                    if line.startswith(b'{"k":"step"'):
                        try:
                            t = float(json.loads(line)["t"])
                        except ValueError:
                            pass  # a torn line
        return t

    def wait_stepping(self, after: float, timeout_s: float) -> float | None:
        """Seconds from ``after`` until both workers took a step after it; None past timeout_s."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.pump()
            ts = [self.last_step(w) for w in SIMS]
            if min(ts) > after:
                return time.time() - after
            time.sleep(0.2)
        return None

    def record(self, **fault: Any) -> None:
        self.faults.append(fault)
        with open(self.faults_path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(fault) + "\n")

    def restart_dead(self) -> None:
        """compose's ``restart: unless-stopped`` for a service that exited by itself."""
        for s in self.services.values():
            if not s.alive():
                rc = s.proc.poll()
                self.record(t=time.time(), service=s.name, kind="exit", rc=rc)
                say(self.t0, f"UNEXPECTED: {s.name} exited by itself (rc {rc}); restarting it")
                time.sleep(self.args.restart_delay_s)
                s.start()

    def fault(self, i: int, name: str, kind: str, rng: np.random.Generator) -> dict[str, Any]:
        s = self.services[name]
        pid = s.proc.pid
        t = time.time()
        if kind == "pause":
            pause_s = float(rng.uniform(1.0, 3.0))
            say(self.t0, f"fault {i}: SIGSTOP {name} (pid {pid}) for {pause_s:.1f} s")
            os.kill(pid, signal.SIGSTOP)
            time.sleep(pause_s)
            os.kill(pid, signal.SIGCONT)
            f = {"t": t, "service": name, "kind": kind, "pause_s": round(pause_s, 2), "t_back": time.time()}
            self.record(**f)
            say(self.t0, f"  SIGCONT {name}")
            return f
        sig = signal.SIGKILL if kind == "kill" else signal.SIGTERM
        say(self.t0, f"fault {i}: {sig.name} {name} (pid {pid})")
        s.proc.send_signal(sig)
        try:
            rc = s.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            say(self.t0, f"  {name} still up 60 s after SIGTERM: SIGKILL")
            s.proc.kill()
            rc = s.proc.wait(timeout=10)
        down = time.time()
        self.record(t=t, service=name, kind=kind, rc=rc)
        time.sleep(self.args.restart_delay_s)
        s.start()
        back = time.time()
        say(self.t0, f"  {name} exited {rc} after {down - t:.1f} s; restarted, ready after {back - t:.1f} s")
        return {"t": t, "service": name, "kind": kind, "rc": rc, "t_back": back}

    def run(self, seconds: float, rng: np.random.Generator | None) -> dict[str, Any]:
        """Faults (when ``rng``) for ``seconds`` from both workers' first step; returns the timings."""
        a = self.args
        if self.wait_stepping(0.0, 180) is None:
            raise RuntimeError(f"the workers took no step within 180 s of the stack's start; see {self.logs}")
        t_start = max(self.first_step(w) for w in SIMS)
        self.t0 = t_start
        say(self.t0, f"both workers stepping; {'faults' if rng is not None else 'no faults'} for {seconds:.0f} s")
        done: list[dict[str, Any]] = []
        next_at = t_start + (rng.uniform(a.min_gap_s, a.max_gap_s) if rng is not None else math.inf)
        next_status = t_start + 30
        while time.time() < t_start + seconds:
            self.pump()
            self.restart_dead()
            now = time.time()
            if now >= next_at and rng is not None:
                name, kind = str(rng.choice(TARGETS)), str(rng.choice(KINDS))
                done.append(self.fault(len(done) + 1, name, kind, rng))
                next_at = time.time() + rng.uniform(a.min_gap_s, a.max_gap_s)
            if now >= next_status:
                next_status = now + 30
                say(self.t0, f"learner logged {self.counters.get('learner-0', 'learner/received'):.0f} transitions, "
                             f"{self.counters.get('learner-0', 'learner/episodes'):.0f} episodes")
            time.sleep(0.2)
        t_end = time.time()
        back = max([f["t_back"] for f in done], default=t_end)
        settle = self.wait_stepping(back, 240)
        say(self.t0, f"faults over; both workers stepping {settle and round(settle, 1)} s after the last recovery")
        return {"t_start": t_start, "t_end": t_end, "faults": done, "settle_s": settle}

    def first_step(self, worker: str) -> float:
        for r in read_ledger(self.ledger(worker)):
            if r["k"] == "step":
                return float(r["t"])
        return math.inf

    def shutdown(self) -> bool:
        """Stations and workers first (the gate aborts their open episodes), then, once the learner has
        logged what the gate sent (its log still for 3 s, nothing held), the gate and the learner.
        Returns whether it settled before the gate was stopped."""
        for name in (*STATIONS, *SIMS):
            s = self.services[name]
            if s.alive():
                self.record(t=time.time(), service=name, kind="stop")
                s.stop(timeout_s=20)
        t_stop, size, since, settled = time.time_ns(), -1, time.monotonic(), False
        deadline = time.monotonic() + 90
        log = self.run_dir / "transitions.log"
        while time.monotonic() < deadline and self.services["learner"].alive():
            self.pump()
            now_size = log.stat().st_size if log.exists() else 0
            if now_size != size:
                size, since = now_size, time.monotonic()
            if (time.monotonic() - since > 3.0 and self.counters.t_last.get("gate-0", 0) > t_stop
                    and self.counters.last.get(("gate-0", "gate/held"), 1) == 0):
                settled = True
                break
            time.sleep(0.2)
        for name in ("gate", "learner"):
            self.record(t=time.time(), service=name, kind="stop")
            self.services[name].stop(timeout_s=60)
        if self.node is not None:
            self.node.close()
        self.services["router"].stop(timeout_s=10)
        return settled

    def kill_all(self) -> None:
        for s in self.services.values():
            if s.alive():
                s.proc.kill()


def transition_times(run_dir: Path) -> list[float]:
    dec = Decoder(TransitionMessage)
    out = []
    for _, payload in read_records(run_dir / "transitions.log"):
        m = dec.decode(payload)
        if isinstance(m, Transition):
            out.append(m.t_ns / 1e9)
    return sorted(out)


def checkpoint_loads(run_dir: Path) -> tuple[bool, str]:
    """checkpoints/last.pt into an agent (hiril.evaluate's loader) that acts on a zero observation."""
    import torch

    from hiril.train.evaluate import load_policy

    try:
        state = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=False)
        shape = tuple(state["obs_shape"])
        agent = load_policy(run_dir, "last.pt", shape, 2)
        a = agent.act(np.zeros((1, *shape), dtype=np.float32), explore=False)[0]
        ok = bool(np.all(np.isfinite(a))) and a.shape == (2,)
        return ok, f"{agent.n_updates} updates, {state['counters']['received']} transitions, action {a.tolist()}"
    except Exception as e:  # noqa: BLE001 - any failure to load is the finding
        return False, f"{type(e).__name__}: {e}"


def analyse(soak: Soak, timing: dict[str, Any], seconds: float, settled: bool) -> dict[str, Any]:
    from hiril.experiments.ledger import LedgerCheckConfig, load

    t0, t1 = timing["t_start"], timing["t_start"] + seconds
    rep = load(LedgerCheckConfig(soak.run_dir, tuple(soak.ledger(w) for w in SIMS), faults=soak.faults_path))
    ends = [float(r["t"]) for w in SIMS for r in read_ledger(soak.ledger(w)) if r["k"] == "step" and "end" in r]
    episodes = sum(1 for t in ends if t0 <= t < t1)
    times = [t for t in transition_times(soak.run_dir) if t >= t0]
    later = bisect.bisect_right(times, timing["t_end"])
    times = times[:later + 1]  # and the first one after the run's end: a stall may last past it
    gaps = np.diff(times) if len(times) > 1 else np.zeros(1)
    i = int(np.argmax(gaps))
    stall_at = times[i] - t0 if len(times) > 1 else 0.0
    before = [f for f in timing["faults"] if f["t"] <= t0 + stall_at]
    cause = f"{before[-1]['kind']} {before[-1]['service']} at {before[-1]['t'] - t0:.1f} s" if before else "no fault"
    steps = {w: sorted(float(r["t"]) for r in read_ledger(soak.ledger(w)) if r["k"] == "step") for w in SIMS}
    resumes = []
    for f in timing["faults"]:  # how soon after the faulted service was back both workers stepped again
        firsts = [ts[j] if (j := bisect.bisect_right(ts, f["t_back"])) < len(ts) else math.inf
                  for ts in steps.values()]
        resumes.append({"fault": f"{f['kind']} {f['service']}", "at_s": round(f["t"] - t0, 1),
                        "both_stepping_after_s": round(max(firsts) - f["t_back"], 2) if max(firsts) < math.inf
                        else None})
    ok_ckpt, ckpt_note = checkpoint_loads(soak.run_dir)
    d = rep.to_dict()
    return {
        "ledger": d, "lost": d["lost"], "duplicated": d["duplicated"], "not_in_ledger": d["not_in_ledger"],
        "episodes": episodes, "episodes_per_min": episodes / (seconds / 60.0),
        "steps_logged": len(times), "longest_stall_s": float(gaps[i]), "longest_stall_at_s": round(stall_at, 1),
        "longest_stall_after": cause,
        "resumes": resumes, "settled": settled, "settle_s": timing["settle_s"],
        "checkpoint_loads": ok_ckpt, "checkpoint": ckpt_note,
        "revoked": {k: int(v) for k, v in sorted(soak.counters.with_prefix("gate-0", "human/revoked/").items())},
        "counters": {k: int(soak.counters.get(s, k)) for s, k in [
            ("gate-0", "gate/resent"), ("gate-0", "gate/held_dropped"), ("gate-0", "gate/spool_recovered"),
            ("learner-0", "learner/duplicates"), ("learner-0", "learner/episodes_cut"),
            ("learner-0", "learner/aborts")]},
    }


def phase(name: str, root: Path, args: argparse.Namespace, seconds: float, rng: np.random.Generator | None
          ) -> dict[str, Any]:
    print(f"== {name}: {seconds:.0f} s in {root}", flush=True)
    soak = Soak(root, args)
    try:
        soak.start()
        timing = soak.run(seconds, rng)
        settled = soak.shutdown()
    except BaseException:
        soak.kill_all()
        raise
    out = analyse(soak, timing, seconds, settled)
    faults = [f for f in soak.faults if f["kind"] in (*KINDS, "exit")]
    out["faults"] = {"count": len(faults), "by_kind": dict(Counter(f["kind"] for f in faults)),
                     "by_service": dict(Counter(f["service"] for f in faults)),
                     "unexpected_exits": sum(1 for f in faults if f["kind"] == "exit")}
    print(f"   {name}: lost {out['lost']}, duplicated {out['duplicated']}, {out['episodes']} episodes "
          f"({out['episodes_per_min']:.1f}/min), longest stall {out['longest_stall_s']:.1f} s, "
          f"checkpoint loads: {out['checkpoint_loads']}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=600.0, help="length of the soaked run (s)")
    ap.add_argument("--baseline-seconds", type=float, default=None,
                    help="length of the undisturbed run (s; default --seconds, 0 = none)")
    ap.add_argument("--seed", type=int, default=0, help="seeds the fault schedule")
    ap.add_argument("--min-gap-s", type=float, default=20.0)
    ap.add_argument("--max-gap-s", type=float, default=60.0)
    ap.add_argument("--restart-delay-s", type=float, default=1.0, help="a killed service is started again after this")
    ap.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer")
    ap.add_argument("--time-limit-s", type=float, default=None, help="the workers' episode time limit (s)")
    ap.add_argument("--work-dir", type=Path, default=None, help="where the runs go (default: a new temp dir)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/chaos.json"))
    a = ap.parse_args(argv)
    if not 0 < a.min_gap_s <= a.max_gap_s:
        ap.error("need 0 < --min-gap-s <= --max-gap-s")
    baseline_s = a.seconds if a.baseline_seconds is None else a.baseline_seconds
    root = a.work_dir or Path(tempfile.mkdtemp(prefix="hiril-chaos-"))
    started = dt.datetime.now().isoformat(timespec="seconds")
    base = phase("undisturbed", root / "undisturbed", a, baseline_s, None) if baseline_s > 0 else None
    soaked = phase("soaked", root / "soaked", a, a.seconds, np.random.default_rng(a.seed))
    ratio = soaked["episodes_per_min"] / base["episodes_per_min"] if base and base["episodes_per_min"] else None
    resumed = all(r["both_stepping_after_s"] is not None for r in soaked["resumes"]) and soaked["settle_s"] is not None
    result = {
        "started": started, "seconds": a.seconds, "baseline_seconds": baseline_s, "seed": a.seed,
        "gaps_s": [a.min_gap_s, a.max_gap_s], "zenoh_mode": a.zenoh_mode, "work_dir": str(root),
        "faults": soaked["faults"], "lost": soaked["lost"], "duplicated": soaked["duplicated"],
        "not_in_ledger": soaked["not_in_ledger"], "explained": soaked["ledger"]["explained"],
        "in_flight_end": soaked["ledger"]["in_flight_end"], "delivered": soaked["ledger"]["delivered"],
        "longest_stall_s": round(soaked["longest_stall_s"], 2), "longest_stall_at_s": soaked["longest_stall_at_s"],
        "longest_stall_after": soaked["longest_stall_after"],
        "baseline_longest_stall_s": round(base["longest_stall_s"], 2) if base else None,
        "episodes_per_min": round(soaked["episodes_per_min"], 2),
        "baseline_episodes_per_min": round(base["episodes_per_min"], 2) if base else None,
        "episodes_per_min_ratio": round(ratio, 3) if ratio is not None else None,
        "resumed_after_every_fault": resumed,
        "max_resume_s": max([r["both_stepping_after_s"] or 0 for r in soaked["resumes"]], default=0.0),
        "revoked": soaked["revoked"], "counters": soaked["counters"],
        "checkpoint_loads": soaked["checkpoint_loads"], "checkpoint": soaked["checkpoint"],
        "baseline_lost": base["lost"] if base else None, "baseline_duplicated": base["duplicated"] if base else None,
        "resumes": soaked["resumes"], "ledger_episodes": soaked["ledger"]["episodes"],
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result), flush=True)
    bad = (result["lost"] or result["duplicated"] or result["not_in_ledger"] or not resumed
           or not result["checkpoint_loads"] or (base and (base["lost"] or base["duplicated"])))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
