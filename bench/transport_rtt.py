"""Zenoh loopback round trip (issue 5 transport layer). Run: python bench/transport_rtt.py

Client A (this process) puts a message -> the router (``python -m hiril.router``
subprocess) -> client B (a spawned process) -> B replies -> router -> A (``--mode peer``:
A and B are peers and the messages take their direct link). Three
variants, interleaved in blocks so background load hits all alike:

  raw     A sends the encoded StepObs bytes, B echoes the bytes unchanged;
  typed   A encodes a StepObs (obs + scene without its road geometry), B decodes and
          validates it and replies with an encoded ActionCmd, A decodes that (sim <-> gate);
  full    as typed, with the whole Scene.to_dict() (road polylines included).

By default the observation and scene come from a real DriveEnv("s0") after 12 steps
(``--scene synthetic`` builds a similar one without libsumo).

Also reports the in-process encode+decode cost of each message, and the takeover
handoff: the gate's StationDesk.request() -> LeaseGrant -> a StationClient process ->
its first OperatorInput accepted by the gate's arbiter (``handoff_*``; the final
gate -> sim ActionCmd hop adds one one-way trip, about half ``raw_rtt``). Prints a
table and ends with ONE JSON line; also writes it to --out.
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import socket
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tyro

from hiril.gate.arbitration import Arbiter, ArbitrationConfig, Source
from hiril.gate.desk import StationDesk
from hiril.router import start_router
from hiril.transport.codec import Decoder, Rejected, encode
from hiril.transport.keys import Keys
from hiril.transport.messages import ActionCmd, StepObs, obs_to_bytes
from hiril.transport.session import Node
from hiril.transport.station import StationClient

KEYS = Keys("bench")


@dataclass(frozen=True)
class BenchConfig:
    obs_dim: int = 48
    """Flat kinematic observation size (float32 values)."""
    vehicles: int = 7
    """Other vehicles in the scene (scenario 0 has 7)."""
    road_points: int = 61
    """Points per road polyline in the 'full' variant (120 m every 2 m)."""
    lanes: int = 3
    """Lanes in the 'full' variant's road."""
    rounds: int = 2000
    """Timed round trips per variant."""
    warmup: int = 200
    """Untimed round trips per variant first."""
    blocks: int = 10
    """Interleaved blocks the rounds are split into."""
    handoffs: int = 300
    """Timed takeover handoffs."""
    scene: str = "env"
    """'env': obs and Scene.to_dict() from a real DriveEnv("s0") (libsumo); 'synthetic': built here."""
    mode: str = "client"
    """Zenoh mode of A and B: client (through the router) or peer (a direct link; the router only
    introduces them)."""
    out: Path = Path("bench/results/transport_rtt.json")
    """Where the final JSON line is also written."""

    def __post_init__(self) -> None:
        if self.rounds < self.blocks or self.blocks < 1:
            raise ValueError("need rounds >= blocks >= 1")
        if self.scene not in ("env", "synthetic"):
            raise ValueError(f"--scene must be 'env' or 'synthetic', got {self.scene!r}")


def make_scene(cfg: BenchConfig, rng: np.random.Generator, road: bool) -> dict[str, Any]:
    """A scene dict with Scene.to_dict()'s layout (hiril.env.scene)."""
    def veh(i: int) -> dict[str, Any]:
        return {"id": f"veh{i}", "x": float(rng.uniform(0, 100)), "y": float(rng.uniform(-5, 5)),
                "heading": float(rng.uniform(-0.2, 0.2)), "speed": float(rng.uniform(3, 5)), "length": 4.5,
                "width": 1.8, "lane_index": int(rng.integers(0, 3)), "vclass": "passenger",
                "s": float(rng.uniform(0, 100)), "d": float(rng.uniform(-5, 5))}
    scene: dict[str, Any] = {
        "t": 1.2, "step": 12, "scenario": "S0",
        "ego": {"x": 10.0, "y": 0.5, "heading": 0.01, "speed": 4.2, "length": 4.5, "width": 1.8,
                "lateral_offset": 0.1, "lane_index": 1, "distance_along_route": 10.0, "steer": 0.02,
                "d": 0.5, "heading_error": 0.01},
        "others": [veh(i) for i in range(cfg.vehicles)], "goal_distance": 90.0, "distance_travelled": 6.0,
        "dt": 0.1, "extra": {},
    }
    if road:
        line = lambda off: [[float(x), float(off + 0.01 * x)] for x in np.linspace(0, 120, cfg.road_points)]  # noqa: E731
        scene["road"] = {
            "num_lanes": cfg.lanes, "lane_width": 3.5, "lane_widths": [3.5] * cfg.lanes,
            "lane_centres": [line(3.5 * i) for i in range(cfg.lanes)],
            "lane_offsets": [3.5 * i for i in range(cfg.lanes)],
            "left_edge": line(3.5 * cfg.lanes), "right_edge": line(-1.75), "centre": line(1.75),
            "centre_spacing": 2.0, "goal_line": [[100.0, -1.75], [100.0, 8.75]], "goal_s": 100.0, "start_s": 4.0,
        }
    return scene


def env_messages(steps: int = 12) -> tuple[StepObs, StepObs]:
    """(without road, with road) StepObs from a real DriveEnv("s0") after ``steps`` steps."""
    from hiril.env import DriveEnv  # libsumo starts here

    env = DriveEnv("s0")
    try:
        obs, info = env.reset(seed=0)
        r = 0.0
        for _ in range(steps):
            obs, r, _, _, info = env.step(np.array([0.0, 0.5], dtype=np.float32))
        scene = env.scene().to_dict()
    finally:
        env.close()
    data, shape = obs_to_bytes(obs)
    info = {k: v for k, v in info.items() if isinstance(v, (bool, int, float, str))}
    no_road = {k: v for k, v in scene.items() if k != "road"}
    make = lambda sc: StepObs(sender="w0", episode=0, step=steps, obs=data, obs_shape=shape,  # noqa: E731
                              reward=float(r), scene=sc, info=info, action_seq=steps - 1)
    return make(no_road), make(scene)


def make_obs(cfg: BenchConfig, rng: np.random.Generator, road: bool) -> StepObs:
    data, shape = obs_to_bytes(rng.uniform(-1, 1, cfg.obs_dim).astype(np.float32))
    return StepObs(sender="w0", episode=3, step=12, obs=data, obs_shape=shape, reward=0.1,
                   scene=make_scene(cfg, rng, road), info={"distance": 6.0}, action_seq=11)


def echo_server(endpoint: str, ready: Any, stop: Any, mode: str = "client") -> None:
    """Client B: reply to every ping (raw: same bytes; typed: decode StepObs, answer an ActionCmd)."""
    node = Node.connect(endpoint, KEYS, "gate", "echo", mode=mode)
    inbox = node.subscribe(f"{KEYS.root}/bench/ping/*", capacity=64)
    dec = Decoder(StepObs)
    node.publish(f"{KEYS.root}/bench/pong", b"hello")  # declare the publisher before timing
    ready.set()
    while not stop.is_set():
        item = inbox.get(timeout=0.1)
        if item is None:
            continue
        if item.key.endswith("/raw"):
            node.publish(f"{KEYS.root}/bench/pong", item.payload)
            continue
        msg = dec.decode(item.payload, key=item.key)
        if isinstance(msg, Rejected):
            raise RuntimeError(f"bench message rejected: {msg}")
        cmd = ActionCmd(sender="echo", episode=msg.episode, step=msg.step, seq=msg.action_seq + 1, action=[0.1, -0.2])
        node.publish(f"{KEYS.root}/bench/pong", cmd)
    node.close()


def station_server(endpoint: str, stop: Any) -> None:
    """A station that holds whatever it is granted and drives [0.3, 0.1]."""
    client = StationClient(Node.connect(endpoint, KEYS, "station", "bench-s1"), operator="bench", kind="expert")
    client.set_input([0.3, 0.1], active=True)
    client.start()
    while not stop.wait(0.1):
        client.events()
    client.close()


def measure_handoffs(endpoint: str, n: int) -> list[float]:
    """ms from StationDesk.request() until the arbiter drives the worker with the station's input."""
    logging.getLogger("hiril.transport.codec").setLevel(logging.ERROR)  # late inputs after release are stale
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    proc = ctx.Process(target=station_server, args=(endpoint, stop), daemon=True)
    proc.start()
    node = Node.connect(endpoint, KEYS, "gate", "bench-gate")
    desk = StationDesk(node, Arbiter(ArbitrationConfig(), time.monotonic), tau=1.0)
    out: list[float] = []
    try:
        deadline = time.monotonic() + 60
        while not desk.arbiter.is_known("bench-s1"):
            desk.poll()
            time.sleep(0.005)
            if time.monotonic() > deadline:
                raise RuntimeError("bench station never registered")
        for i in range(n + 20):
            t0 = time.perf_counter()
            desk.request("w0", du=2.0)
            while desk.control("w0").source is not Source.HUMAN:
                desk.poll()
                time.sleep(0.0001)
                if time.perf_counter() - t0 > 2.0:
                    raise RuntimeError("handoff took over 2 s")
            if i >= 20:  # warm-up
                out.append((time.perf_counter() - t0) * 1e3)
            desk.release("w0")
            t1 = time.monotonic()
            while time.monotonic() - t1 < 0.01:  # let the revoke land
                desk.poll()
                time.sleep(0.001)
    finally:
        node.close()
        stop.set()
        proc.join(10)
        if proc.is_alive():
            proc.kill()
    return out


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def codec_us(msg: StepObs, n: int = 2000) -> float:
    dec = Decoder(StepObs)
    t0 = time.perf_counter()
    for _ in range(n):
        dec.decode(encode(msg))
    return (time.perf_counter() - t0) / n * 1e6


def main(cfg: BenchConfig) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    if cfg.scene == "env":
        step_msg, full_msg = env_messages()
    else:
        step_msg, full_msg = make_obs(cfg, rng, road=False), make_obs(cfg, rng, road=True)
    msgs = {"raw": step_msg, "typed": step_msg, "full": full_msg}
    payloads = {k: encode(m) for k, m in msgs.items()}
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    router = start_router(f"tcp/127.0.0.1:{port}")
    ctx = mp.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=echo_server, args=(router.endpoint, ready, stop, cfg.mode), daemon=True)
    proc.start()
    node = Node.connect(router.endpoint, KEYS, "sim", "w0", mode=cfg.mode)
    cmd_dec = Decoder(ActionCmd)
    rtt: dict[str, list[float]] = {k: [] for k in msgs}
    try:
        if not ready.wait(60):
            raise RuntimeError("echo process did not start")
        pong = node.subscribe(f"{KEYS.root}/bench/pong", capacity=64)

        def round_trip(variant: str) -> float:
            t0 = time.perf_counter()
            node.publish(f"{KEYS.root}/bench/ping/{variant}", payloads[variant] if variant == "raw" else msgs[variant])
            item = pong.get(timeout=2.0)
            if item is None:
                raise RuntimeError(f"no reply within 2 s ({variant})")
            if variant != "raw" and isinstance(cmd_dec.decode(item.payload), Rejected):
                raise RuntimeError("reply rejected")
            return (time.perf_counter() - t0) * 1e3

        deadline = time.monotonic() + 30
        while cfg.mode == "peer" and not list(node.session.info.peers_zid()):  # until A and B linked directly
            if time.monotonic() > deadline:
                raise RuntimeError("the peers never linked directly")
            time.sleep(0.02)
        while pong.get(timeout=0.05) is None:  # until B's subscription is routed
            if time.monotonic() > deadline:
                raise RuntimeError("echo never answered")
            node.publish(f"{KEYS.root}/bench/ping/raw", b"x")
        while pong.get(timeout=0.2) is not None:
            pass
        for variant in msgs:
            for _ in range(cfg.warmup):
                round_trip(variant)
        per_block = cfg.rounds // cfg.blocks
        for _ in range(cfg.blocks):
            for variant in msgs:
                rtt[variant] += [round_trip(variant) for _ in range(per_block)]
        node.close()
        stop.set()
        proc.join(10)
        handoff = measure_handoffs(router.endpoint, cfg.handoffs)
    finally:
        node.close()
        stop.set()
        proc.join(10)
        if proc.is_alive():
            proc.kill()
        router.stop()

    codec = {k: codec_us(m) for k, m in msgs.items() if k != "raw"}
    path = "A -> router -> B -> router -> A" if cfg.mode == "client" else "A -> B -> A (peers, direct link)"
    print(f"loopback round trip {path}, {len(rtt['raw'])} rounds per variant:")
    print(f"  {'variant':8s} {'bytes':>7s} {'p50 ms':>8s} {'p99 ms':>8s} {'mean ms':>8s} {'codec us':>9s}")
    for k in msgs:
        us = f"{codec[k]:9.1f}" if k in codec else f"{'-':>9s}"
        print(f"  {k:8s} {len(payloads[k]):7d} {pct(rtt[k], .5):8.3f} {pct(rtt[k], .99):8.3f} "
              f"{statistics.fmean(rtt[k]):8.3f} {us}")
    print(f"takeover handoff request -> first accepted input, {len(handoff)} handoffs: "
          f"p50 {pct(handoff, .5):.3f} ms, p99 {pct(handoff, .99):.3f} ms")
    result: dict[str, Any] = {
        "rtt_p50_ms": round(pct(rtt["typed"], .5), 4), "rtt_p99_ms": round(pct(rtt["typed"], .99), 4),
        "payload_bytes": len(payloads["typed"]),
        "raw_rtt_p50_ms": round(pct(rtt["raw"], .5), 4), "raw_rtt_p99_ms": round(pct(rtt["raw"], .99), 4),
        "full_scene_rtt_p50_ms": round(pct(rtt["full"], .5), 4),
        "full_scene_rtt_p99_ms": round(pct(rtt["full"], .99), 4),
        "full_scene_payload_bytes": len(payloads["full"]),
        "handoff_p50_ms": round(pct(handoff, .5), 4), "handoff_p99_ms": round(pct(handoff, .99), 4),
        "codec_us": round(codec["typed"], 2), "full_scene_codec_us": round(codec["full"], 2),
        "rounds": len(rtt["typed"]),
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
    }
    line = json.dumps(result)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    cfg.out.write_text(line + "\n")
    print(line)
    return result


if __name__ == "__main__":
    main(tyro.cli(BenchConfig))
