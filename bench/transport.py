"""End-to-end numbers of the distributed stack on loopback (issue 5), measured side by side.

    python bench/transport.py [--seconds 10] [--rounds 3] [--spin-us 2000] [--zenoh-mode peer|client]
                              [--out bench/results/transport.json]

Phases (one router; every service a real process), each in two settings: "sleep" (the
services' default: a process waiting for its answer sleeps) and "spin" (gate and sims with
--spin-us: they poll while an answer is due):
  embedded     hiril.train.loop.Trainer's episode loop in this process, no learning, no takeovers
  1 worker     gate (tau huge: no takeovers) + 1 sim + a learner with --no-train taking every
               transition: env steps/s (distributed_vs_embedded), step RTT (sim -> gate -> sim,
               measured by the sim from publishing s_t to receiving its ActionCmd), and the gate's
               share of it (turnaround: StepObs received -> its ActionCmd published)
  learner off  gate (--hold-mb 0) + 1 sim, then + 2 sims, no learner (the issue's definition of
               two_worker_scaling): summed env steps/s
  handoff      gate (tau ~ median DU) + 1 sim + 1 expert station: the gate's takeover decision
               (LeaseGrant) -> the station's action goes out to the worker (gate's clock)
  local        the 1 worker, learner off and handoff phases again with hiril.sim --inference local
               (the worker computes a_RL and DU; only takeover requests wait for the gate), on the
               sleep setting's gates (a gate serves both kinds of worker); in every round, right after
               the sleep phases, so each ratio has its gate-mode twin measured minutes apart
Every phase but handoff repeats in --rounds interleaved rounds (each phase starts its own gate,
learner and sims and stops them after: no service idles beside a measured one) and every figure
is the median over the rounds, the
ratios of each round's back-to-back pair: this shared machine drifts by 1.5x within minutes.
The services run in --zenoh-mode peer (as hiril.up and compose.yaml start them) unless told
--zenoh-mode client. Ends with one JSON line: the sleep figures under the issue's keys, the
spin figures under the same keys + "_spin", the local-inference figures as local_* (issue 17),
and the cores each part kept busy in the learner-off phases (local_cores_busy_{1,2}w: sims, gate,
router, this bench, idle_services: any other service, none since each phase starts its own) with
the ceiling they put on two-worker scaling on this machine (local_two_worker_ceiling,
two_worker_ceiling: cores / cores busy with one worker).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hiril.router import start_router  # noqa: E402
from hiril.transport.codec import Decoder, Rejected  # noqa: E402
from hiril.transport.keys import Keys  # noqa: E402
from hiril.transport.messages import Metrics  # noqa: E402
from hiril.transport.session import Node  # noqa: E402
from hiril.up import procs  # noqa: E402

RUN = "bench"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system, all threads) process ``pid`` has used; 0 once it is gone."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return 0.0
    return (int(f[11]) + int(f[12])) / _TICK  # fields 14 and 15 of proc(5): utime, stime


class CoreMeter:
    """Cores each group of processes kept busy over a window (CPU seconds / wall seconds): why two
    workers on this machine scale as they do. Groups: the phase's sims, its gate, the router, this
    bench process (the embedded loop is idle then; the metrics subscribers), the other (idle) services."""

    def __init__(self, groups: dict[str, list[int]]) -> None:
        self.groups = groups
        self.t0, self.c0 = time.monotonic(), {g: sum(map(cpu_s, ps)) for g, ps in groups.items()}

    def cores(self) -> dict[str, float]:
        dt = time.monotonic() - self.t0
        out = {g: (sum(map(cpu_s, ps)) - self.c0[g]) / dt for g, ps in self.groups.items()}
        out["total"] = sum(out.values())
        return out


class Services:
    """The bench's service processes on one router, each started with the flags every bench service
    shares (endpoint, --zenoh-mode, its run, metrics every 0.2 s); ``running`` lists the live ones."""

    def __init__(self, endpoint: str, zenoh_mode: str) -> None:
        self.endpoint, self.zenoh_mode = endpoint, zenoh_mode
        self.running: list[procs.ServiceProcess] = []

    def start(self, run: str, module: str, *args: str) -> procs.ServiceProcess:
        common = ["--zenoh", self.endpoint, "--zenoh-mode", self.zenoh_mode, "--run", run, "--metrics-every-s",
                  "0.2", "--log-level", "WARNING"]
        p = procs.start(module, common + list(args), timeout_s=120)
        self.running.append(p)
        return p

    def stop(self, p: procs.ServiceProcess) -> None:
        p.stop()
        self.running.remove(p)


def embedded_rate(seconds: float, scenario: str = "0") -> float:
    """Env steps/s of the embedded trainer (hiril.train.loop.Trainer's own episode loop: propose, Eq. (22),
    env step, Eq. (25), replay add, metrics) with no learning and no takeovers (tau huge)."""
    from hiril.agents.options import LearnConfig
    from hiril.gate.intervention import InterventionConfig
    from hiril.train.loop import TrainConfig, Trainer

    cfg = TrainConfig(scenario=scenario, intervention=InterventionConfig(threshold="fixed", tau_risk=1e9),
                      learn=LearnConfig(learning_starts=10**9), episodes=10**6,
                      threads=1, progress=False, run_dir=Path(tempfile.mkdtemp(prefix="hiril-bench-emb-")) / "run")
    trainer = Trainer(cfg)
    try:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            trainer.run_episode()
        return trainer.total_steps / (time.perf_counter() - t0)
    finally:
        trainer.close()


class Metered:
    """Collects every Metrics message of the run."""

    def __init__(self, endpoint: str, run: str = RUN) -> None:
        self.node = Node.connect(endpoint, Keys(run), "station", "bench-observer")
        self.q = self.node.subscribe(self.node.keys.metrics_all, capacity=65536)
        self.dec = Decoder(Metrics)
        self.msgs: list[Metrics] = []

    def pump(self) -> None:
        for it in self.q.drain():
            m = self.dec.decode(it.payload)
            if not isinstance(m, Rejected):
                self.msgs.append(m)

    def forget(self, senders: list[str]) -> None:
        """Drop what earlier processes with these ids reported (the local phases reuse the sleep
        phases' runs, so a new w0's rate must not start from the old w0's count)."""
        time.sleep(0.3)  # the stopped process's last Metrics may still be on its way
        self.pump()
        self.msgs = [m for m in self.msgs if m.sender not in senders]

    def latest(self, sender: str) -> dict[str, float]:
        self.pump()
        ms = [m for m in self.msgs if m.sender == sender]
        return dict(ms[-1].values) if ms else {}

    def wait_stepping(self, senders: list[str], timeout_s: float) -> None:
        """Until every sender's metrics report env steps: a process is READY once its session is
        open, but its first step waits for the gate to see it (on a loaded machine, seconds)."""
        deadline = time.monotonic() + timeout_s
        while not all(self.latest(s).get("rollout/env_steps", 0) > 0 for s in senders):
            if time.monotonic() > deadline:
                seen = {s: self.latest(s).get("rollout/env_steps") for s in senders}
                raise RuntimeError(f"no env steps reported within {timeout_s:.0f} s by {seen} "
                                   "(None: no metrics at all); is the gate of this run up?")
            time.sleep(0.05)

    def rate(self, senders: list[str], seconds: float, warmup: float, start_timeout_s: float = 60.0) -> float:
        """Summed rollout/env_steps per second of ``senders`` over ``seconds``, counted from
        ``warmup`` after every sender has stepped (so that slow start-ups are not measured)."""
        self.wait_stepping(senders, start_timeout_s)
        time.sleep(warmup)
        t0, s0 = time.time_ns(), sum(self.latest(s).get("rollout/env_steps", 0) for s in senders)
        time.sleep(seconds)
        t1, s1 = time.time_ns(), sum(self.latest(s).get("rollout/env_steps", 0) for s in senders)
        if s1 <= s0:
            raise RuntimeError(f"{senders} reported no new env steps in {seconds} s ({s0} -> {s1}): "
                               "the workers stalled; see the services' warnings above")
        return (s1 - s0) / ((t1 - t0) / 1e9)

    def close(self) -> None:
        self.node.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="measurement window per phase (s)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="interleaved rounds of all phases; figures are medians over them")
    ap.add_argument("--warmup", type=float, default=3.0,
                    help="skipped at the start of each phase, counted from every worker's first step (s)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/transport.json"))
    ap.add_argument("--scene-every", type=int, default=0, help="hiril.sim --scene-every (0: scene on demand)")
    ap.add_argument("--batch-window-ms", type=float, default=1.0, help="hiril.gate --batch-window-ms")
    ap.add_argument("--spin-us", type=float, default=2000.0,
                    help="the gate's and sims' --spin-us in the *_spin phases (the default phases sleep)")
    ap.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                    help="the services' --zenoh-mode (peer: direct links, as hiril.up and compose.yaml run them)")
    a = ap.parse_args()
    if a.rounds < 1 or a.seconds <= 0 or a.warmup < 0 or not a.spin_us > 0:
        ap.error("--rounds must be >= 1, --seconds > 0, --warmup >= 0 and --spin-us > 0")
    sim_args = ["--scene-every", str(a.scene_every)]
    gate_args = ["--batch-window-ms", str(a.batch_window_ms)]
    spin = {"sleep": [], "spin": ["--spin-us", str(a.spin_us)]}
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(endpoint, timeout_s=30)
    tmp = Path(tempfile.mkdtemp(prefix="hiril-bench-"))
    # Settings of the sims: the lockstep ones (gate inference) and local inference on the sleep gates,
    # with the spool hiril.up and compose give local workers (its appends are part of the figure).
    lockstep = ["--inference", "gate"]  # named, whatever hiril.sim's default
    local = ["--inference", "local", "--spool-dir", str(tmp / "spool")]
    sims = {"sleep": ("sleep", lockstep), "local": ("sleep", local), "spin": ("spin", [*spin["spin"], *lockstep])}
    launcher = Services(endpoint, a.zenoh_mode)
    start, stop, running = launcher.start, launcher.stop, launcher.running

    def groups(sims: list[procs.ServiceProcess], gate: procs.ServiceProcess) -> dict[str, list[int]]:
        mine = {id(p) for p in [*sims, gate]}
        return {"sims": [p.proc.pid for p in sims], "gate": [gate.proc.pid], "router": [router.proc.pid],
                "bench": [os.getpid()], "idle_services": [p.proc.pid for p in running if id(p) not in mine]}

    def nan(d: dict[str, float], k: str) -> float:
        return d.get(k, float("nan"))

    # One run per (setting, learner), its gate (and learner) started for each phase and stopped after
    # it: only the measured phase's services run (idle ones kept ~0.17 cores busy on 2026-12-23).
    # "ingest": a learner with --no-train takes every transition (as in training, minus the updates);
    # "off": no learner (the gate sends to nobody, --hold-mb 0), the two-worker scaling.
    runs = {(st, ln): f"{RUN}-{st}-{ln}" for st in spin for ln in ("ingest", "off")}
    obs = {run: Metered(endpoint, run) for run in runs.values()}
    rounds: list[dict[str, float]] = []

    def services(st: str, ln: str, tag: str, tau: str = "1e9") -> list[procs.ServiceProcess]:
        """Run (st, ln)'s gate, and its learner for "ingest", fresh for one phase."""
        run = runs[st, ln]
        ps = ([start(run, "hiril.learner", "--run-dir", str(tmp / f"{run}-{tag}"), "--no-train")]
              if ln == "ingest" else [])
        ps.append(start(run, "hiril.gate", "--threshold", "fixed", "--tau-risk", tau, *gate_args, *spin[st],
                        *(["--hold-mb", "0"] if ln == "off" else [])))
        obs[run].forget(["gate-0", "learner-0"])  # what the phase before reported under the same ids
        return ps

    def stop_all(ps: list[procs.ServiceProcess]) -> None:
        for p in reversed(ps):
            stop(p)

    try:
        for r in range(a.rounds):  # interleaved, so that the machine's drift hits every phase alike
            row = {"embedded": embedded_rate(a.seconds)}  # no service runs meanwhile
            for st, (gs, extra) in sims.items():
                run, m = runs[gs, "ingest"], obs[runs[gs, "ingest"]]
                phase = services(gs, "ingest", f"{st}-{r}")
                m.forget(["w0", "w1"])
                s0 = start(run, "hiril.sim", "--worker-id", "w0", "--seed", str(2 * r), *sim_args, *extra)
                row[f"one_{st}"] = m.rate(["w0"], a.seconds, a.warmup)
                v, g = m.latest("w0"), m.latest("gate-0")
                row.update({f"rtt50_{st}": nan(v, "transport/step_rtt_p50_ms"),
                            f"rtt99_{st}": nan(v, "transport/step_rtt_p99_ms"),
                            f"dec50_{st}": nan(g, "gate/decide_ms_p50"), f"dec99_{st}": nan(g, "gate/decide_ms_p99"),
                            f"turn50_{st}": nan(g, "gate/turnaround_ms_p50"),
                            f"turn99_{st}": nan(g, "gate/turnaround_ms_p99"),
                            f"infer50_{st}": nan(v, "sim/infer_ms_p50"), f"infer99_{st}": nan(v, "sim/infer_ms_p99")})
                stop(s0)
                stop_all(phase)
                run, m = runs[gs, "off"], obs[runs[gs, "off"]]
                phase = services(gs, "off", f"{st}-{r}")
                gate = phase[-1]
                m.forget(["w0", "w1"])
                s0 = start(run, "hiril.sim", "--worker-id", "w0", "--seed", str(2 * r), *sim_args, *extra)
                meter = CoreMeter(groups([s0], gate))
                row[f"one_off_{st}"] = m.rate(["w0"], a.seconds, a.warmup)
                row.update({f"cores1_{st}_{k}": v for k, v in meter.cores().items()})
                g = m.latest("gate-0")
                b0 = (g.get("gate/batches", 0), g.get("gate/batched_rows", 0))
                s1 = start(run, "hiril.sim", "--worker-id", "w1", "--seed", str(2 * r + 1), *sim_args, *extra)
                meter = CoreMeter(groups([s0, s1], gate))
                row[f"two_off_{st}"] = m.rate(["w0", "w1"], a.seconds, a.warmup)
                row.update({f"cores2_{st}_{k}": v for k, v in meter.cores().items()})
                g2 = m.latest("gate-0")
                row[f"rows_{st}"] = (g2.get("gate/batched_rows", 0) - b0[1]) / max(g2.get("gate/batches", 0) - b0[0], 1)
                stop(s1)
                stop(s0)
                stop_all(phase)
            rounds.append(row)
            print(f"round {r + 1}/{a.rounds}: embedded {row['embedded']:.0f} steps/s; 1 worker (learner ingesting) "
                  f"{row['one_sleep']:.0f} / spinning {row['one_spin']:.0f}; learner off: 1 worker "
                  f"{row['one_off_sleep']:.0f} / {row['one_off_spin']:.0f}, 2 workers {row['two_off_sleep']:.0f} / "
                  f"{row['two_off_spin']:.0f}; step RTT p99 {row['rtt99_sleep']:.2f} / {row['rtt99_spin']:.2f} ms; "
                  f"local inference: 1 worker {row['one_local']:.0f}, learner off 1 / 2 workers "
                  f"{row['one_off_local']:.0f} / {row['two_off_local']:.0f}", flush=True)

        def med(f) -> float:  # median over the rounds
            return float(statistics.median(f(x) for x in rounds))

        res: dict[str, object] = {}
        for st in spin:
            sfx = "" if st == "sleep" else "_spin"
            res.update({
                f"step_rtt_p50_ms{sfx}": round(med(lambda x, st=st: x[f"rtt50_{st}"]), 3),
                f"step_rtt_p99_ms{sfx}": round(med(lambda x, st=st: x[f"rtt99_{st}"]), 3),
                f"gate_decide_p50_ms{sfx}": round(med(lambda x, st=st: x[f"dec50_{st}"]), 3),
                f"gate_decide_p99_ms{sfx}": round(med(lambda x, st=st: x[f"dec99_{st}"]), 3),
                f"gate_turnaround_p50_ms{sfx}": round(med(lambda x, st=st: x[f"turn50_{st}"]), 3),
                f"gate_turnaround_p99_ms{sfx}": round(med(lambda x, st=st: x[f"turn99_{st}"]), 3),
                f"distributed_1w_steps_per_s{sfx}": round(med(lambda x, st=st: x[f"one_{st}"]), 1),
                f"distributed_1w_learner_off_steps_per_s{sfx}": round(med(lambda x, st=st: x[f"one_off_{st}"]), 1),
                f"distributed_2w_learner_off_steps_per_s{sfx}": round(med(lambda x, st=st: x[f"two_off_{st}"]), 1),
                # Each round's pair was measured back to back; the median of the per-round ratios.
                f"distributed_vs_embedded{sfx}": round(med(lambda x, st=st: x[f"one_{st}"] / x["embedded"]), 3),
                f"two_worker_scaling{sfx}": round(med(lambda x, st=st: x[f"two_off_{st}"] / x[f"one_off_{st}"]), 3),
                f"rows_per_gate_batch_2w{sfx}": round(med(lambda x, st=st: x[f"rows_{st}"]), 2),
            })
        res["embedded_steps_per_s"] = round(med(lambda x: x["embedded"]), 1)
        res.update({  # local inference (issue 17): the same phases, the worker computing a_RL and DU
            "local_distributed_1w_steps_per_s": round(med(lambda x: x["one_local"]), 1),
            "local_distributed_1w_learner_off_steps_per_s": round(med(lambda x: x["one_off_local"]), 1),
            "local_distributed_2w_learner_off_steps_per_s": round(med(lambda x: x["two_off_local"]), 1),
            "local_distributed_vs_embedded": round(med(lambda x: x["one_local"] / x["embedded"]), 3),
            "local_two_worker_scaling": round(med(lambda x: x["two_off_local"] / x["one_off_local"]), 3),
            # Cores kept busy while 1 / 2 local workers step with the learner off (CoreMeter). On C cores,
            # two workers can at best reach C / cores_1w times the one worker's rate (if nothing else
            # costs more per step with two): the ceiling the 1.6 target must fit under.
            **{f"local_cores_busy_{n}w": {k: round(med(lambda x, n=n, k=k: x[f"cores{n}_local_{k}"]), 3)
                                          for k in ("sims", "gate", "router", "bench", "idle_services", "total")}
               for n in (1, 2)},
            "local_two_worker_ceiling": round(med(lambda x: min(2.0, (os.cpu_count() or 1)
                                                                / x["cores1_local_total"])), 3),
            "two_worker_ceiling": round(med(lambda x: min(2.0, (os.cpu_count() or 1) / x["cores1_sleep_total"])), 3),
            "local_infer_p50_ms": round(med(lambda x: x["infer50_local"]), 3),
            "local_infer_p99_ms": round(med(lambda x: x["infer99_local"]), 3),
        })
        hrun = runs["sleep", "ingest"]
        for pre, extra in (("", lockstep), ("local_", local)):  # a fresh gate each: its own window
            phase = services("sleep", "ingest", f"handoff-{pre}", tau="0.00503")
            obs[hrun].forget(["w0"])
            sim = start(hrun, "hiril.sim", "--worker-id", "w0", "--seed", "0", *sim_args, *extra)
            op = start(hrun, "hiril.operator", "--station-id", "op-0", "--model", "expert")
            obs[hrun].wait_stepping(["w0"], 60.0)
            time.sleep(a.warmup + a.seconds)
            h, v = obs[hrun].latest("gate-0"), obs[hrun].latest("w0")
            res.update({f"{pre}handoff_p50_ms": round(h.get("gate/handoff_ms_p50", float("nan")), 3),
                        f"{pre}handoff_p99_ms": round(h.get("gate/handoff_ms_p99", float("nan")), 3),
                        f"{pre}handoff_samples": int(h.get("gate/handoff_n", 0))})
            if pre:  # the worker's wait on the steps it asks the gate about (takeover requests)
                res.update(local_request_rtt_p50_ms=round(v.get("sim/request_rtt_ms_p50", float("nan")), 3),
                           local_request_rtt_p99_ms=round(v.get("sim/request_rtt_ms_p99", float("nan")), 3),
                           local_requests_share=round(v.get("sim/requests", 0)
                                                      / max(v.get("rollout/env_steps", 1), 1), 3))
            stop(op)
            stop(sim)
            stop_all(phase)
    finally:
        for m in obs.values():
            m.close()
        for p in reversed(list(running)):
            p.stop()
        router.stop()

    res.update(rounds=a.rounds, seconds=a.seconds, scene_every=a.scene_every, batch_window_ms=a.batch_window_ms,
               spin_us=a.spin_us, zenoh_mode=a.zenoh_mode)
    print(f"{'':40s}{'sleep':>10s}{'spin':>10s}{'target':>10s}")
    for k, t in [("step_rtt_p50_ms", ""), ("step_rtt_p99_ms", "<= 2"), ("gate_decide_p99_ms", ""),
                 ("gate_turnaround_p50_ms", ""), ("gate_turnaround_p99_ms", ""),
                 ("distributed_1w_steps_per_s", ""), ("distributed_1w_learner_off_steps_per_s", ""),
                 ("distributed_2w_learner_off_steps_per_s", ""), ("distributed_vs_embedded", ">= 0.8"),
                 ("two_worker_scaling", ">= 1.6"), ("rows_per_gate_batch_2w", "")]:
        print(f"{k:40s}{res[k]!s:>10s}{res[k + '_spin']!s:>10s}{t:>10s}")
    print(f"{'embedded_steps_per_s':40s}{res['embedded_steps_per_s']!s:>10s}")
    print(f"{'handoff_p99_ms':40s}{res['handoff_p99_ms']!s:>10s}{'':>10s}{'<= 20':>10s}")
    print(f"{'local inference':40s}{'local':>10s}{'gate':>10s}{'target':>10s}")
    for k, g, t in [("local_distributed_vs_embedded", "distributed_vs_embedded", ">= 0.85"),
                    ("local_two_worker_scaling", "two_worker_scaling", ">= 1.6"),
                    ("local_handoff_p99_ms", "handoff_p99_ms", "<= 20"),
                    ("local_distributed_1w_steps_per_s", "distributed_1w_steps_per_s", ""),
                    ("local_request_rtt_p99_ms", "step_rtt_p99_ms", "")]:
        print(f"{k:40s}{res[k]!s:>10s}{res[g]!s:>10s}{t:>10s}")
    print(f"{'two-worker ceiling on this machine':40s}{res['local_two_worker_ceiling']!s:>10s}"
          f"{res['two_worker_ceiling']!s:>10s}   ({os.cpu_count()} cores / cores busy with 1 worker)")
    for n in (1, 2):
        c = res[f"local_cores_busy_{n}w"]
        print(f"  local, {n} worker(s), cores busy: " + ", ".join(f"{k} {v:.2f}" for k, v in c.items()))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
