"""End-to-end numbers of the distributed stack on loopback (issue 5), measured side by side.

    python bench/transport.py [--seconds 10] [--rounds 3] [--zenoh-mode peer|client] [--out bench/results/transport.json]

Phases (one router; every service a real process, learner with --no-train):
  embedded  hiril.train.Trainer's episode loop in this process, no learning, no takeovers
  1 worker  gate (tau huge: no takeovers) + 1 sim: env steps/s, step RTT (sim -> gate -> sim,
            measured by the sim from publishing s_t to receiving its ActionCmd), and the gate's
            share of it (turnaround: StepObs received -> its ActionCmd published)
  2 workers same gate + 2 sims: summed env steps/s
  handoff   gate (tau ~ median DU) + 1 sim + 1 expert station: the gate's takeover decision
            (LeaseGrant) -> the station's action goes out to the worker (gate's clock)
The embedded / 1 worker / 2 workers phases repeat in --rounds interleaved rounds (the sims
restart each round; the gate and learner stay) and every figure is the median over the rounds,
the ratios of each round's back-to-back pair: this shared machine drifts by 1.5x within minutes.
The services run in --zenoh-mode peer (as hiril.up and compose.yaml start them) unless told
--zenoh-mode client. Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import sys
import tempfile
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hiril.router import start_router  # noqa: E402
from hiril.services import procs  # noqa: E402
from hiril.transport.codec import Decoder, Rejected  # noqa: E402
from hiril.transport.keys import Keys  # noqa: E402
from hiril.transport.messages import Metrics  # noqa: E402
from hiril.transport.session import Node  # noqa: E402

RUN = "bench"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def embedded_rate(seconds: float, scenario: str = "0") -> float:
    """Env steps/s of the embedded trainer (hiril.train.Trainer's own episode loop: propose, Eq. (22),
    env step, Eq. (25), replay add, metrics) with no learning and no takeovers (tau huge)."""
    from hiril.train import TrainConfig, Trainer

    cfg = TrainConfig(scenario=scenario, threshold="fixed", tau_risk=1e9, learning_starts=10**9, episodes=10**6, threads=1,
                      progress=False, run_dir=Path(tempfile.mkdtemp(prefix="hiril-bench-emb-")) / "run")
    trainer = Trainer(cfg)
    try:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            trainer._run_episode()
        return trainer.total_steps / (time.perf_counter() - t0)
    finally:
        trainer.close()


class Metered:
    """Collects every Metrics message of the run."""

    def __init__(self, endpoint: str) -> None:
        self.node = Node.connect(endpoint, Keys(RUN), "station", "bench-observer")
        self.q = self.node.subscribe(self.node.keys.metrics_all, capacity=65536)
        self.dec = Decoder(Metrics)
        self.msgs: list[Metrics] = []

    def pump(self) -> None:
        for it in self.q.drain():
            m = self.dec.decode(it.payload)
            if not isinstance(m, Rejected):
                self.msgs.append(m)

    def latest(self, sender: str) -> dict[str, float]:
        self.pump()
        ms = [m for m in self.msgs if m.sender == sender]
        return dict(ms[-1].values) if ms else {}

    def rate(self, senders: list[str], seconds: float, warmup: float) -> float:
        """Summed rollout/env_steps per second of ``senders`` over ``seconds`` after ``warmup``."""
        time.sleep(warmup)
        self.pump()
        t0, s0 = time.time_ns(), sum(self.latest(s).get("rollout/env_steps", 0) for s in senders)
        time.sleep(seconds)
        t1, s1 = time.time_ns(), sum(self.latest(s).get("rollout/env_steps", 0) for s in senders)
        return (s1 - s0) / ((t1 - t0) / 1e9)

    def close(self) -> None:
        self.node.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="measurement window per phase (s)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="interleaved rounds of embedded / 1 worker / 2 workers; figures are medians over them")
    ap.add_argument("--warmup", type=float, default=3.0, help="skipped at the start of each phase (s)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/transport.json"))
    ap.add_argument("--scene-every", type=int, default=0, help="hiril.sim --scene-every (0: scene on demand)")
    ap.add_argument("--batch-window-ms", type=float, default=1.0, help="hiril.gate --batch-window-ms")
    ap.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                    help="the services' --zenoh-mode (peer: direct links, as hiril.up and compose.yaml run them)")
    a = ap.parse_args()
    if a.rounds < 1 or a.seconds <= 0:
        ap.error("--rounds must be >= 1 and --seconds > 0")
    sim_args = ["--scene-every", str(a.scene_every)]
    gate_args = ["--batch-window-ms", str(a.batch_window_ms)]

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(endpoint, timeout_s=30)
    tmp = Path(tempfile.mkdtemp(prefix="hiril-bench-"))
    common = ["--zenoh", endpoint, "--zenoh-mode", a.zenoh_mode, "--run", RUN, "--metrics-every-s", "0.2",
              "--log-level", "WARNING"]
    running: list[procs.ServiceProcess] = []

    def start(module: str, *args: str) -> procs.ServiceProcess:
        p = procs.start(module, common + list(args), timeout_s=120)
        running.append(p)
        return p

    def stop(p: procs.ServiceProcess) -> None:
        p.stop()
        running.remove(p)

    def nan(d: dict[str, float], k: str) -> float:
        return d.get(k, float("nan"))

    obs = Metered(endpoint)
    rounds: list[dict[str, float]] = []
    try:
        start("hiril.learner", "--run-dir", str(tmp / "run"), "--no-train")
        gate = start("hiril.gate", "--tau-risk", "1e9", *gate_args)
        for r in range(a.rounds):  # interleaved, so that the machine's drift hits every phase alike
            row = {"embedded": embedded_rate(a.seconds)}  # no sim runs meanwhile: the services are idle
            s0 = start("hiril.sim", "--worker-id", "w0", "--seed", str(2 * r), *sim_args)
            row["one"] = obs.rate(["w0"], a.seconds, a.warmup)
            v, g = obs.latest("w0"), obs.latest("gate-0")
            row.update(rtt50=nan(v, "transport/step_rtt_p50_ms"), rtt99=nan(v, "transport/step_rtt_p99_ms"),
                       dec50=nan(g, "gate/decide_ms_p50"), dec99=nan(g, "gate/decide_ms_p99"),
                       turn50=nan(g, "gate/turnaround_ms_p50"), turn99=nan(g, "gate/turnaround_ms_p99"))
            b0 = (g.get("gate/batches", 0), g.get("gate/batched_rows", 0))
            s1 = start("hiril.sim", "--worker-id", "w1", "--seed", str(2 * r + 1), *sim_args)
            row["two"] = obs.rate(["w0", "w1"], a.seconds, a.warmup)
            g2 = obs.latest("gate-0")
            row["rows"] = (g2.get("gate/batched_rows", 0) - b0[1]) / max(g2.get("gate/batches", 0) - b0[0], 1)
            stop(s1)
            stop(s0)
            rounds.append(row)
            print(f"round {r + 1}/{a.rounds}: embedded {row['embedded']:.0f}, 1 worker {row['one']:.0f}, "
                  f"2 workers {row['two']:.0f} steps/s; step RTT p50 {row['rtt50']:.2f} p99 {row['rtt99']:.2f} ms",
                  flush=True)

        def med(f) -> float:  # median over the rounds
            return float(statistics.median(f(x) for x in rounds))

        emb, one, two = med(lambda x: x["embedded"]), med(lambda x: x["one"]), med(lambda x: x["two"])
        rtt50, rtt99 = med(lambda x: x["rtt50"]), med(lambda x: x["rtt99"])
        dec50, dec99 = med(lambda x: x["dec50"]), med(lambda x: x["dec99"])
        turn50, turn99 = med(lambda x: x["turn50"]), med(lambda x: x["turn99"])
        rows_per_batch = med(lambda x: x["rows"])
        dist_vs_emb = med(lambda x: x["one"] / x["embedded"])  # each round's pair was measured back to back
        scaling = med(lambda x: x["two"] / x["one"])
        stop(gate)
        start("hiril.gate", "--tau-risk", "0.00503", *gate_args)
        start("hiril.sim", "--worker-id", "w0", "--seed", "0", *sim_args)
        start("hiril.operator", "--station-id", "op-0", "--model", "expert")
        time.sleep(a.warmup + a.seconds)
        h = obs.latest("gate-0")
        ho50, ho99, ho_n = (h.get("gate/handoff_ms_p50", float("nan")), h.get("gate/handoff_ms_p99", float("nan")),
                            h.get("gate/handoff_n", 0))
    finally:
        obs.close()
        for p in reversed(list(running)):
            p.stop()
        router.stop()

    res = {"step_rtt_p50_ms": round(rtt50, 3), "step_rtt_p99_ms": round(rtt99, 3),
           "handoff_p50_ms": round(ho50, 3), "handoff_p99_ms": round(ho99, 3), "handoff_samples": int(ho_n),
           "gate_decide_p50_ms": round(dec50, 3), "gate_decide_p99_ms": round(dec99, 3),
           "gate_turnaround_p50_ms": round(turn50, 3), "gate_turnaround_p99_ms": round(turn99, 3),
           "embedded_steps_per_s": round(emb, 1), "distributed_1w_steps_per_s": round(one, 1),
           "distributed_2w_steps_per_s": round(two, 1), "distributed_vs_embedded": round(dist_vs_emb, 3),
           "two_worker_scaling": round(scaling, 3), "rows_per_gate_batch_2w": round(rows_per_batch, 2),
           "rounds": a.rounds, "seconds": a.seconds, "scene_every": a.scene_every, "batch_window_ms": a.batch_window_ms,
           "zenoh_mode": a.zenoh_mode}
    print(f"{'':28s}{'measured':>12s}{'target':>10s}")
    for k, t in [("step_rtt_p50_ms", ""), ("step_rtt_p99_ms", "<= 2"), ("gate_decide_p99_ms", ""),
                 ("gate_turnaround_p50_ms", ""), ("gate_turnaround_p99_ms", ""),
                 ("handoff_p99_ms", "<= 20"), ("embedded_steps_per_s", ""), ("distributed_1w_steps_per_s", ""),
                 ("distributed_2w_steps_per_s", ""), ("distributed_vs_embedded", ">= 0.8"),
                 ("two_worker_scaling", ">= 1.6")]:
        print(f"{k:28s}{res[k]:>12}{t:>10s}")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
