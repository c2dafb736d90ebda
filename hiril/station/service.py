"""``python -m hiril.operator``: a simulated operator station (expert / erroneous / novice).

    python -m hiril.operator --zenoh tcp/HOST:7447 --run default --station-id op-0 --model expert

It attaches through the same protocol a person's console uses
(:class:`hiril.transport.station.StationClient`: liveliness token, StationStatus,
leases, OperatorInput at >= 20 Hz). While it holds a worker it reads that worker's
StepObs, rebuilds the Scene (the road comes with step 0, or from a get on
``sim/<worker>/scene`` when it joined mid-episode), drives with the operator model
(hiril.operators.models.make_operator) and pushes each action at once, tagged with the
step it answers (OperatorInput.step), so the lockstep worker never waits for a timer.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from typing import Any

import msgspec

from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import check_id
from hiril.transport.messages import LeaseGrant, LeaseRevoke, Preemption, StepObs
from hiril.transport.service import (
    MetricsTicker,
    ServiceConfig,
    announce_ready,
    connect,
    default_id,
    parse_cli,
    setup_logging,
    stop_on_signals,
)
from hiril.transport.session import Node
from hiril.transport.station import StationClient

log = logging.getLogger("hiril.operator")

MODELS = ("expert", "erroneous", "novice")


@dataclass(frozen=True)
class OperatorConfig(ServiceConfig):
    """One simulated operator station."""

    station_id: str = ""
    """Station id (key chunk); default op-<hostname>-<pid>."""
    model: str = "expert"
    """Operator model: expert, erroneous (25% random actions) or novice."""
    seed: int = 0
    """Seeds the model's randomness (erroneous, novice)."""
    rank: int = 0
    """Preemption rank (a higher rank may preempt a lower one)."""
    input_hz: float = 50.0
    """Heartbeat/input rate while holding a lease (>= 20 Hz)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.station_id:
            check_id(self.station_id, "--station-id")
        if self.model not in MODELS:
            raise ValueError(f"--model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.input_hz < 20:
            raise ValueError(f"--input-hz must be >= 20 (the lease heartbeat rule), got {self.input_hz}")


class SimulatedStation:
    """Drives the worker it holds with an operator model; call :meth:`run_once` in a loop."""

    def __init__(self, cfg: OperatorConfig, node: Node) -> None:
        from hiril.operators.models import make_operator

        self.cfg, self.node = cfg, node
        self.client = StationClient(node, operator=f"{cfg.model}:{node.ident}", kind=cfg.model, rank=cfg.rank,
                                    input_hz=cfg.input_hz)
        self.model = make_operator(cfg.model, seed=cfg.seed)
        self.obs_q = node.subscribe(node.keys.obs_all, capacity=1024)
        self.dec = Decoder(StepObs, counter=self.client.counter)
        self.latest: dict[str, StepObs] = {}
        self.roads: dict[tuple[str, int], dict[str, Any]] = {}
        self.answered: tuple[str, int, int] | None = None  # (worker, episode, step) last acted on
        self.episode_of_model: tuple[str, int] | None = None
        self.metrics = MetricsTicker(node, cfg.metrics_every_s, cfg.router_lost_warn_s)
        self.counts = {"grants": 0, "revokes": 0, "preempted": 0, "actions": 0, "scene_queries": 0}

    def start(self) -> None:
        # A simulated operator's dead-man is always held: without this the client's first periodic
        # input of the first lease (before the first action) said "released", and the gate let the
        # fallback drive that step.
        self.client.set_input([0.0, 0.0], active=True, step=-1)
        self.client.start()

    def _scene(self, msg: StepObs) -> dict[str, Any] | None:
        """The full scene of ``msg``'s step: from the message (+ cached road) or a get to the worker."""
        road = self.roads.get((msg.sender, msg.episode))
        if road is not None and "ego" in msg.scene:
            return {**msg.scene, "road": road}
        self.counts["scene_queries"] += 1  # no scene in this StepObs, or joined mid-episode
        for blob in self.node.get(self.node.keys.scene(msg.sender), timeout_s=1.0):
            d = msgspec.msgpack.decode(blob)
            if d.get("episode") == msg.episode and d.get("step") == msg.step:
                self.roads[(msg.sender, msg.episode)] = d["road"]
                return d
        return None

    def _act(self) -> None:
        from hiril.env.scene import Scene

        lease = self.client.lease
        if lease is None:
            return
        msg = self.latest.get(lease.worker)
        if msg is None or self.answered == (lease.worker, msg.episode, msg.step) or msg.terminated or msg.truncated:
            return
        scene = self._scene(msg)
        if scene is None:
            return
        if self.episode_of_model != (lease.worker, msg.episode):
            self.model.reset(seed=self.cfg.seed * 100_003 + msg.episode)
            self.episode_of_model = (lease.worker, msg.episode)
        action = self.model.act(Scene.from_dict(scene))
        self.client.set_input([float(action[0]), float(action[1])], active=True, step=msg.step)
        self.client.push()
        self.answered = (lease.worker, msg.episode, msg.step)
        self.counts["actions"] += 1

    def run_once(self) -> None:
        for n in self.client.events(timeout=0.0):
            if isinstance(n, LeaseGrant) and n.station == self.node.ident:
                self.counts["grants"] += 1
                self.answered = None
                log.info("lease granted: worker %s epoch %d (DU %.3f)", n.worker, n.epoch, n.du)
            elif isinstance(n, (LeaseRevoke, Preemption)):
                self.counts["revokes" if isinstance(n, LeaseRevoke) else "preempted"] += 1
                if self.client.lease is None:
                    self.client.set_input([0.0, 0.0], active=True, step=-1)
                log.info("lease ended: %s", n)
        # Short wait: a LeaseGrant arrives on the client's queue, not this one (1 ms to notice it).
        item = self.obs_q.get(timeout=0.001 if self.client.lease is None else 0.005)
        for it in ([item] if item else []) + self.obs_q.drain():
            msg = self.dec.decode(it.payload, key=it.key)
            if isinstance(msg, Rejected):
                continue
            self.latest[msg.sender] = msg
            if msg.step == 0 and "road" in msg.scene:
                self.roads[(msg.sender, msg.episode)] = msg.scene["road"]
                for k in [k for k in self.roads if k[0] == msg.sender and k[1] < msg.episode]:
                    del self.roads[k]
        self._act()
        if self.metrics.due():
            self.metrics.publish({**{f"station/{k}": v for k, v in self.counts.items()},
                                  "station/inputs_sent": self.client.inputs_sent, **self.client.counter.as_metrics()})

    def close(self) -> None:
        self.client.close()


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(OperatorConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    stop = stop_on_signals()
    node = connect(cfg, "station", cfg.station_id or default_id("op"))
    station = SimulatedStation(cfg, node)
    try:
        station.start()
        announce_ready("operator", node.ident, cfg.zenoh)
        while not stop.is_set():
            station.run_once()
        return 0
    finally:
        station.close()  # closes the node too


if __name__ == "__main__":
    sys.exit(main())
