"""What batching a local worker's steps buys (hiril.sim --batch-steps), measured side by side.

    python bench/step_batch.py [--seconds 6] [--rounds 3] [--batch-steps 32] [--out bench/results/step_batch.json]

A local-inference worker sends the gate every step it takes on its own. With ``--batch-steps 1``
each goes as its own message (a publish in the worker, a subscriber callback, a queue hand-off
and a loop pass in the gate, per step); by default they go in StepBatch messages of up to
``--batch-steps`` or ``--batch-ms``. Phases, each in both settings, interleaved over ``--rounds``
(this shared machine drifts by 1.5x within minutes): one worker, then two, against a gate with
no learner (``--hold-mb 0``: the issue's two-worker scaling) and tau far above any DU (no
takeovers). Measured: summed env steps/s, and the cores each part kept busy (CPU s / wall s of
the sims, the gate, the router: bench/transport.py's CoreMeter), from which the gate's CPU per
step. Only the phase's own services run (none idles beside it). Ends with one JSON line:
``{single,batched}_{1w,2w}_steps_per_s``, ``{single,batched}_two_worker_scaling``,
``{single,batched}_cores_busy_1w`` (sims, gate, router, total), ``{single,batched}_gate_cpu_us_per_step``,
``{single,batched}_two_worker_ceiling`` (cores / cores busy with one worker),
``batched_vs_single_1w`` and ``gate_cpu_batched_vs_single``: medians over the rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from transport import CoreMeter, Metered, Services, free_port  # noqa: E402

from hiril.router import start_router  # noqa: E402
from hiril.sim.worker import SimConfig  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=6.0, help="measured seconds per phase")
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds after every worker steps, before measuring")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (figures: medians)")
    ap.add_argument("--batch-steps", type=int, default=SimConfig.batch_steps,
                    help="the batched setting's hiril.sim --batch-steps (default: hiril.sim's)")
    ap.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    a = ap.parse_args()
    if a.rounds < 1 or a.seconds <= 0 or a.warmup < 0 or not 2 <= a.batch_steps <= 1024:
        ap.error("--rounds must be >= 1, --seconds > 0, --warmup >= 0, --batch-steps 2-1024")
    settings = {"single": ["--batch-steps", "1"], "batched": ["--batch-steps", str(a.batch_steps)]}
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(endpoint, timeout_s=30)
    tmp = Path(tempfile.mkdtemp(prefix="hiril-bench-batch-"))
    services = Services(endpoint, a.zenoh_mode)
    start, stop, running = services.start, services.stop, services.running

    rounds: list[dict[str, float]] = []
    try:
        for r in range(a.rounds):
            row: dict[str, float] = {}
            for name, extra in settings.items():
                run = f"batch-{name}-{r}"
                m = Metered(endpoint, run)
                gate = start(run, "hiril.gate", "--threshold", "fixed", "--tau-risk", "1e9", "--hold-mb", "0")
                sim = ["hiril.sim", "--scenario", "0", "--inference", "local", "--spool-dir", str(tmp / run), *extra]
                s0 = start(run, sim[0], "--worker-id", "w0", "--seed", str(2 * r), *sim[1:])
                m.wait_stepping(["w0"], 90.0)
                meter = CoreMeter({"sims": [s0.proc.pid], "gate": [gate.proc.pid], "router": [router.proc.pid]})
                row[f"{name}_1w"] = m.rate(["w0"], a.seconds, a.warmup)
                row.update({f"{name}_cores1_{k}": v for k, v in meter.cores().items()})
                s1 = start(run, sim[0], "--worker-id", "w1", "--seed", str(2 * r + 1), *sim[1:])
                m.wait_stepping(["w0", "w1"], 90.0)
                meter = CoreMeter({"sims": [s0.proc.pid, s1.proc.pid], "gate": [gate.proc.pid],
                                   "router": [router.proc.pid]})
                row[f"{name}_2w"] = m.rate(["w0", "w1"], a.seconds, a.warmup)
                row.update({f"{name}_cores2_{k}": v for k, v in meter.cores().items()})
                msgs = m.latest("w0").get("sim/step_messages", float("nan"))
                row[f"{name}_steps_per_message"] = m.latest("w0").get("rollout/env_steps", float("nan")) / max(msgs, 1)
                for p in (s1, s0, gate):
                    stop(p)
                m.close()
            rounds.append(row)
            print(f"round {r + 1}/{a.rounds}: " + "; ".join(
                f"{n}: 1 worker {row[f'{n}_1w']:.0f}, 2 workers {row[f'{n}_2w']:.0f} steps/s, gate "
                f"{row[f'{n}_cores1_gate']:.2f} cores" for n in settings), flush=True)

        def med(f) -> float:
            return float(statistics.median(f(x) for x in rounds))

        res: dict[str, object] = {}
        for n in settings:
            res.update({
                f"{n}_1w_steps_per_s": round(med(lambda x, n=n: x[f"{n}_1w"]), 1),
                f"{n}_2w_steps_per_s": round(med(lambda x, n=n: x[f"{n}_2w"]), 1),
                f"{n}_two_worker_scaling": round(med(lambda x, n=n: x[f"{n}_2w"] / x[f"{n}_1w"]), 3),
                f"{n}_cores_busy_1w": {k: round(med(lambda x, n=n, k=k: x[f"{n}_cores1_{k}"]), 3)
                                       for k in ("sims", "gate", "router", "total")},
                f"{n}_gate_cpu_us_per_step": round(med(lambda x, n=n: 1e6 * x[f"{n}_cores1_gate"] / x[f"{n}_1w"]), 1),
                f"{n}_two_worker_ceiling": round(med(lambda x, n=n: min(2.0, (os.cpu_count() or 1)
                                                                        / x[f"{n}_cores1_total"])), 3),
                f"{n}_steps_per_message": round(med(lambda x, n=n: x[f"{n}_steps_per_message"]), 2),
            })
        res["batched_vs_single_1w"] = round(med(lambda x: x["batched_1w"] / x["single_1w"]), 3)
        res["gate_cpu_batched_vs_single"] = round(med(lambda x: (x["batched_cores1_gate"] / x["batched_1w"])
                                                      / (x["single_cores1_gate"] / x["single_1w"])), 3)
        res.update({"batch_steps": a.batch_steps, "rounds": a.rounds, "seconds": a.seconds,
                    "cores": os.cpu_count(), "load_avg_1m": round(os.getloadavg()[0], 2),
                    "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())})
        line = json.dumps(res, sort_keys=True)
        if a.out is not None:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(line + "\n")
        print(line)
        return 0
    finally:
        for p in list(running):
            p.stop()
        router.stop()


if __name__ == "__main__":
    sys.exit(main())
