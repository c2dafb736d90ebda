"""Operator console latency: key press in the browser -> action applied in the simulator.
Run: python bench/console.py [--presses 60]

A real stack on 127.0.0.1 (router, learner --no-train, gate with tau_risk = 0 so the
console holds the worker, one sim worker, ``python -m hiril.console``) and Debian's
headless Chromium (playwright). The page holds Space (dead-man closed, action [0, 0])
and presses ArrowUp / ArrowDown alternately at random moments (np.random.Generator,
--seed), so every press changes the action. For each press:

  key_to_action   the key event's time (performance.timeOrigin + event.timeStamp, epoch
                  ms, read from the page) -> the first ActionCmd carrying the new accel
                  (source human, this console's station) reaching a subscriber here: the
                  gate forwards a changed input at once as an ActionCmd *update* and the
                  paced worker drives the ego with it from its arrival on, within the
                  current 0.1 s step (late binding, docs/protocol.md), so this is
                  press -> applied. ``via_update`` = share of presses that went that way
                  (the rest arrived just before a step boundary, in a regular command).
  key_to_frame    press -> the first frame the page drew with the ego responding to it: the
                  page predicts the held ego with its own input (hiril/console/static/predict.js,
                  the env's bicycle model), so this is the wait for the next animation frame,
                  read from the page (window.hiril.responses: the key event's time -> the end
                  of the first frame drawn with it, both epoch ms on the page's clock).
  key_to_state    press -> the first StepObs published after that command: the first
                  authoritative state that includes the input (bounded below by the wait for
                  the step to end; the worker publishes at 10 steps/s). This was key_to_frame
                  before the page predicted the ego.
  prediction      the page's reconciliation over the run: predict_error_m_* (at each state,
                  how far the last state's prediction was from the new state's, m),
                  predict_snap_max_m (the largest correction drawn in one frame: predict.js
                  SNAP_M bounds it), predict_resets (states too far off to blend: a jump),
                  predict_rate (the worker's measured pace, simulated / wall-clock time).
  worker check    the worker's own count of applied updates (human/late_inputs metric)
                  must be > 0, or the run is reported as failed.

And the gate's cost of the operator's intention view (hiril.gate.intention: a_RL rolled 2 s
ahead with its DU, computed every step of the held worker), from the gate's own metrics,
side by side with its per-step decision (the batched a_RL + DU call) in the same run:
``intention_ms_p50/p99`` against ``decide_ms_p50/p99`` (the budget: intention p99 < 0.5 ms), on the
wall clock and on the gate thread's CPU clock (``*_cpu_ms_*``: without the time a loaded machine
gives other processes in between). Also, in this process and before the stack starts, the same
two on one real S1 state in a loop (``hot_*``: no stack, no sleeps; the floor of what they cost),
with the intention as the gate computes it (compiled, hiril.gate.compiled, where numba is installed:
``intention_compiled``) beside the Python rollout (``hot_intention_python_*``) and their ratio
(``hot_intention_python_vs_compiled``, p50s).

Prints them side by side (p50 / p99 / max) and ends with ONE JSON line
(``key_to_action_p99_ms``, ...), also written to --out.
"""

from __future__ import annotations

import json
import socket
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tyro

from hiril.gate.config import GateConfig
from hiril.router import start_router
from hiril.sim.worker import SimConfig
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import Keys
from hiril.transport.messages import ActionCmd, Metrics, StepObs
from hiril.transport.session import Node
from hiril.up import procs

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@dataclass(frozen=True)
class BenchConfig:
    presses: int = 60
    """Key presses measured."""
    seed: int = 0
    """Seeds the press timing."""
    out: Path = Path("bench/results/console.json")
    """Where the final JSON line is also written."""
    inference: str = SimConfig.inference
    """The worker's --inference (gate: the gate decides every step, decide_ms_* are its figures;
    local: the worker does, and only the held steps go through the gate)."""
    intention_compiled: bool = GateConfig.intention_compiled
    """The gate's --intention-compiled (hiril.gate.compiled): run the bench with and without it to
    compare the two in the stack (the hot loop always times both)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Tap:
    """(epoch ms at receipt, message) of every ActionCmd and StepObs of the run."""

    def __init__(self, node: Node) -> None:
        root = node.keys.root
        self.subs = [(node.subscribe(f"{root}/sim/*/cmd", 65536), Decoder(ActionCmd), []),
                     (node.subscribe(node.keys.obs_all, 65536), Decoder(StepObs), [])]
        self.offset_ms = time.time() * 1e3 - time.monotonic() * 1e3  # monotonic receipt -> epoch ms
        self.lock, self.stop = threading.Lock(), threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        while not self.stop.wait(0.002):
            for q, dec, out in self.subs:
                for it in q.drain():
                    m = dec.decode(it.payload)
                    if not isinstance(m, Rejected):
                        with self.lock:
                            out.append((it.t_recv * 1e3 + self.offset_ms, m))

    def cmds(self) -> list[tuple[float, ActionCmd]]:
        with self.lock:
            return list(self.subs[0][2])

    def obs(self) -> list[tuple[float, StepObs]]:
        with self.lock:
            return list(self.subs[1][2])


def _late_inputs(node: Node, timeout_s: float = 5.0) -> int:
    """The sim worker's human/late_inputs metric (it publishes metrics about once a second)."""
    q = node.subscribe(node.keys.metrics_all, 1024)
    dec = Decoder(Metrics)
    deadline, best = time.monotonic() + timeout_s, 0
    while time.monotonic() < deadline:
        for it in q.drain():
            m = dec.decode(it.payload)
            if not isinstance(m, Rejected) and m.sender == "sim-0":
                best = max(best, int(m.values.get("human/late_inputs", 0)))
        if best:
            break
        time.sleep(0.05)
    return best


def _gate_timings(node: Node, timeout_s: float = 5.0) -> dict[str, float]:
    """The gate's gate/{intention,decide}[_cpu]_ms_{p50,p99} and _n (its latest 2000 samples of each)."""
    q = node.subscribe(node.keys.metrics_all, 1024)
    dec = Decoder(Metrics)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for it in q.drain():
            m = dec.decode(it.payload)
            if not isinstance(m, Rejected) and m.role == "gate" and "gate/intention_ms_p99" in m.values:
                return {k[len("gate/"):]: float(v) for k, v in m.values.items()
                        if k.startswith(("gate/intention", "gate/decide"))}
        time.sleep(0.05)
    return {}


def _hot_loop(rounds: int = 300) -> dict[str, float]:
    """CPU ms of one intention (IntentionPlanner.plan, the gate's defaults) and of the gate's decision
    (Gate.propose, one row) on one real state, in a loop, side by side: hot_{intention,decide}_cpu_ms_*."""
    from hiril.agents import make_agent
    from hiril.env import DriveEnv
    from hiril.gate.decision import Gate
    from hiril.gate.intention import IntentionPlanner
    from hiril.gate.intervention import InterventionConfig

    g = GateConfig(zenoh="tcp/127.0.0.1:7447")
    env = DriveEnv("s1")
    try:
        obs, _ = env.reset(seed=1)
        step0 = env.scene().to_dict()
        layout = {"obs": "kinematic", "k_nearest": env.cfg.k_nearest, "obs_gaps": env.cfg.obs_gaps,
                  "obs_slots": env.cfg.obs_slots, "step_length": env.cfg.step_length, "vehicle": asdict(env.model)}
        for _ in range(10):
            obs, *_ = env.step(np.array([0.0, 0.5], np.float32))
    finally:
        env.close()
    agent = make_agent("hiril", obs.shape, 2, g.agent_config())
    gate = Gate(agent, InterventionConfig(), has_operator=True)
    planner = IntentionPlanner(agent, g.intention_steps, g.intention_every, g.intention_du_points)
    python = IntentionPlanner(agent, g.intention_steps, g.intention_every, g.intention_du_points, compiled=False)
    out: dict[str, float] = {"intention_compiled": float(planner.compiled)}
    for name, fn in (("decide", lambda: gate.propose(obs[None], explore=True)),
                     ("intention", lambda: planner.plan("w", 0, step0["road"], layout, obs, np.zeros(2), 0.1)),
                     ("intention_python", lambda: python.plan("w", 0, step0["road"], layout, obs, np.zeros(2), 0.1))):
        ts = []
        for _ in range(rounds):
            t = time.thread_time()
            fn()
            ts.append((time.thread_time() - t) * 1e3)
        ts = ts[rounds // 10:]  # the first tenth warms up
        out[f"hot_{name}_cpu_ms_p50"], out[f"hot_{name}_cpu_ms_p99"] = pct(ts, 0.5), pct(ts, 0.99)
    out["hot_intention_python_vs_compiled"] = out["hot_intention_python_cpu_ms_p50"] / out["hot_intention_cpu_ms_p50"]
    return out


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), 100 * q)) if xs else float("nan")


def main(cfg: BenchConfig) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    rng = np.random.default_rng(cfg.seed)
    hot = _hot_loop()
    logs = Path(tempfile.mkdtemp(prefix="bench-console-"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--zenoh", endpoint, "--run", "bench", "--log-level", "WARNING"]
    router = start_router(endpoint, timeout_s=30)
    children: list[procs.ServiceProcess] = []
    samples: list[tuple[float, float, bool]] = []  # (key_to_action ms, key_to_state ms, via update)
    frames: list[float] = []  # key_to_frame ms: press -> first frame drawn with it (the page's prediction)
    missed = 0
    try:
        for module, args in [("hiril.learner", ["--run-dir", str(logs / "run"), "--no-train"]),
                             ("hiril.gate", ["--threshold", "fixed", "--tau-risk", "0", "--max-wait-s", "0.3"]
                              + ([] if cfg.intention_compiled else ["--no-intention-compiled"])),
                             ("hiril.sim", ["--worker-id", "sim-0", "--scenario", "1", "--time-limit-s", "600",
                                            "--inference", cfg.inference]),
                             ("hiril.console", ["--port", "0", "--console-id", "bench"])]:
            children.append(procs.start(module, common + args, 120, logs / f"{module}.log"))
        url = next(x for x in children[-1].lines if " READY " in x).split()[-1]
        node = Node.connect(endpoint, Keys("bench"), "station", "bench-tap")
        tap = Tap(node)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page()
            page.goto(url)
            page.fill("#operator", "bench")
            page.click("#connect")
            page.wait_for_function("window.hiril.state === 'leased'", timeout=60_000)
            station = page.evaluate("window.hiril.station")
            page.keyboard.down("Space")
            time.sleep(0.5)
            for i in range(cfg.presses):
                page.wait_for_function("window.hiril.state === 'leased'", timeout=60_000)
                key, accel = ("ArrowUp", 1.0) if i % 2 == 0 else ("ArrowDown", -1.0)
                n_keys = page.evaluate("window.hiril.keyTimes.length")
                n_resp = page.evaluate("window.hiril.responses.length")
                page.keyboard.down(key)
                time.sleep(float(rng.uniform(0.15, 0.35)))
                page.keyboard.up(key)
                time.sleep(float(rng.uniform(0.10, 0.30)))
                t_key = page.evaluate(f"window.hiril.keyTimes[{n_keys}].t_ms")
                resp = [r for r in page.evaluate(f"window.hiril.responses.slice({n_resp})") if r["key_ms"] == t_key]
                if resp:
                    frames.append(resp[0]["frame_ms"] - t_key)
                hit = [(t, c.update) for t, c in tap.cmds() if t >= t_key and c.source == "human"
                       and c.station == station and c.action[1] == accel]
                nxt = [t for t, o in tap.obs() if hit and t >= hit[0][0]]
                if not hit or not nxt:
                    missed += 1
                    continue
                samples.append((hit[0][0] - t_key, nxt[0] - t_key, hit[0][1]))
            pred = page.evaluate("window.hiril.pred.summary()")  # every lease's reconciliation
            page.keyboard.up("Space")
            fps = []
            for _ in range(3):  # the page counts its redraws per second (window.hiril.fps)
                time.sleep(1.0)
                fps.append(float(page.evaluate("window.hiril.fps")))
            browser.close()
        late_inputs = _late_inputs(node)
        gate = _gate_timings(node)
        tap.stop.set()
        tap.t.join(5)
        node.close()
    finally:
        for c in reversed(children):
            c.stop()
        router.stop()
    total = [a for a, _, _ in samples]
    state = [b for _, b, _ in samples]
    frame = frames
    via_update = float(np.mean([u for _, _, u in samples])) if samples else float("nan")
    print(f"key press -> action applied in the simulator, {len(samples)} presses ({missed} missed), loopback, "
          f"a person's worker paced at 0.1 s/step; {100 * via_update:.0f}% applied within the step as updates, "
          f"worker counted {late_inputs} applied updates:")
    print(f"  {'':14s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}")
    for name, xs in (("key_to_action", total), ("key_to_frame", frame), ("key_to_state", state)):
        print(f"  {name:14s} {pct(xs, .5):8.1f} {pct(xs, .99):8.1f} {max(xs, default=float('nan')):8.1f}")
    print(f"the page's prediction: {pred['reconciled']} states reconciled, {pred['resets']} reset; error "
          f"p50 {pct(pred['errs'], .5):.3f} m, p99 {pct(pred['errs'], .99):.3f} m; largest correction in one frame "
          f"{pred['maxSnapM']:.3f} m; worker pace {pred['rate']:.2f} x wall clock")
    if gate:
        print(f"the gate's cost per step, {int(gate.get('intention_n', 0))} intentions / "
              f"{int(gate.get('decide_n', 0))} decisions (latest <= 2000 each):")
        print(f"  {'':14s} {'wall p50':>9s} {'wall p99':>9s} {'cpu p50':>9s} {'cpu p99':>9s}   ms")
        for name in ("intention", "decide"):
            print(f"  {name:14s}" + "".join(f" {gate.get(name + suffix, float('nan')):9.3f}" for suffix in (
                "_ms_p50", "_ms_p99", "_cpu_ms_p50", "_cpu_ms_p99")))
        print(f"  {'in a hot loop':14s} intention {hot['hot_intention_cpu_ms_p50']:.3f} / "
              f"{hot['hot_intention_cpu_ms_p99']:.3f} ({'compiled' if hot['intention_compiled'] else 'Python'}; "
              f"in Python {hot['hot_intention_python_cpu_ms_p50']:.3f} / "
              f"{hot['hot_intention_python_cpu_ms_p99']:.3f}), "
              f"decide {hot['hot_decide_cpu_ms_p50']:.3f} / {hot['hot_decide_cpu_ms_p99']:.3f} cpu ms p50 / p99")
    if not late_inputs:
        raise SystemExit("the worker applied no late input: late binding is not working")
    if not gate.get("intention_n"):
        raise SystemExit("the gate computed no intention for the held worker: the view is not working")
    result = {"key_to_action_p50_ms": round(pct(total, .5), 2), "key_to_action_p99_ms": round(pct(total, .99), 2),
              "key_to_frame_p50_ms": round(pct(frame, .5), 2), "key_to_frame_p99_ms": round(pct(frame, .99), 2),
              "key_to_frame_n": len(frame),  # presses with a frame drawn while the lease was held
              "key_to_state_p50_ms": round(pct(state, .5), 2), "key_to_state_p99_ms": round(pct(state, .99), 2),
              "predict_error_m_p50": round(pct(pred["errs"], .5), 4),
              "predict_error_m_p99": round(pct(pred["errs"], .99), 4),
              "predict_snap_max_m": round(pred["maxSnapM"], 4), "predict_reconciled": pred["reconciled"],
              "predict_resets": pred["resets"], "predict_rate": round(pred["rate"], 3),
              "via_update": round(via_update, 3), "worker_late_inputs": late_inputs,
              "view_fps_median": float(np.median(fps)),  # redraws per second of the live view, 3 one-second reads
              **{f"{k}": round(v, 4) for k, v in gate.items()},  # intention_ms_p99 (budget 0.5) beside decide_ms_p99
              **{k: round(v, 4) for k, v in hot.items()},
              "presses": len(samples), "missed": missed,
              "config": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}}
    line = json.dumps(result)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    cfg.out.write_text(line + "\n")
    print(line)
    return result


if __name__ == "__main__":
    main(tyro.cli(BenchConfig))
    sys.exit(0)
