"""``python -m hiril.learner``: replay, updates, checkpoints, versioned weights, metrics.

    python -m hiril.learner --zenoh tcp/HOST:7447 --run default --algo hiril --run-dir runs/dist

Takes the gate's labelled Transitions (``transitions/<worker>``), appends each one to the
durable log ``<run-dir>/transitions.log`` (hiril.services.translog) *before* adding it to
the prioritized replay, makes ``updates_per_step`` agent updates per transition after
``learning_starts`` (Algorithm 1, the same ``BaseAgent.update`` as the embedded trainer),
publishes a new weights version every ``publish_every`` updates, fills one
:class:`hiril.metrics.EpisodeRecorder` per (worker, episode) from the transitions and
writes the finished episodes to ``episodes.jsonl``: the embedded trainer's definitions.

Restart with the same ``--run-dir``: the checkpoint (agent, replay with priorities,
counters, open episodes, log offset) is loaded and every log record after that offset is
added to replay again, so no delivered transition is lost.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hiril.replay.buffer import ReplayConfig
from hiril.services.common import (
    MetricsTicker,
    ServiceConfig,
    announce_ready,
    connect,
    parse_cli,
    setup_logging,
    stop_on_signals,
)
from hiril.services.learner_state import LearnerState
from hiril.services.weights import encode_policy, sha256
from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter
from hiril.transport.keys import check_id
from hiril.transport.messages import EpisodeAbort, TransitionMessage, WeightsMeta
from hiril.transport.session import Node

log = logging.getLogger("hiril.learner")
DRAIN_QUIET_S = 0.1  # at shutdown, a transition queue quiet this long is taken to be empty (s)


@dataclass(frozen=True)
class LearnerConfig(ServiceConfig):
    """The learner (one per run)."""

    learner_id: str = "learner-0"
    algo: str = "hiril"
    """Agent: hiril, td3, iarl or hula (must match the gate's)."""
    seed: int = 0
    """Agent seed (must match the gate's)."""
    run_dir: Path = Path("runs/dist")
    """Run directory: transitions.log, episodes.jsonl, train_stats.jsonl, checkpoints/."""
    du_mode: str = "dual"
    """HiRIL risk: dual, epistemic or aleatoric."""
    bc: bool = True
    """Behaviour cloning on human samples (Eq. (32))."""
    bc_weight: float = 100.0
    """lambda of Eq. (32) (hiril.train's default; docs/hiril.md)."""
    q_normalize: bool = True
    """Divide the actor's Q term by mean |Q| (TD3+BC), as hiril.train does."""
    risk_difference: bool = True
    """The Eq. (28) risk-difference priority (hiril)."""
    expl_decay_steps: int = 30_000
    """Exploration decay (Eq. (21)); must match the gate's."""
    learning_starts: int = 256
    """Transitions received before the first update."""
    updates_per_step: float = 1.0
    """Updates per received transition after learning_starts (Algorithm 1: 1)."""
    max_updates_per_pass: int = 8
    """At most this many updates between two looks at the bus (keeps weights/queries responsive)."""
    publish_every: int = 50
    """Publish a new weights version every this many updates."""
    checkpoint_every_s: float = 60.0
    """Write a checkpoint this often (s), and at exit."""
    train: bool = True
    """--no-train: only log and count transitions (benchmarks)."""
    threads: int = 1
    """torch CPU threads."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Prioritized replay (Tables A1-A2)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_id(self.learner_id, "--learner-id")
        if self.learning_starts < 0 or self.updates_per_step < 0 or self.max_updates_per_pass < 1:
            raise ValueError("--learning-starts >= 0, --updates-per-step >= 0 and --max-updates-per-pass >= 1 needed")
        if self.publish_every < 1 or self.checkpoint_every_s <= 0 or self.threads < 1:
            raise ValueError("--publish-every >= 1, --checkpoint-every-s > 0 and --threads >= 1 needed")
        self.train_config()

    def train_config(self) -> Any:
        from hiril.train_config import TrainConfig

        return TrainConfig(algo=self.algo, seed=self.seed, du_mode=self.du_mode, bc=self.bc,  # type: ignore[arg-type]
                           bc_weight=self.bc_weight, risk_difference=self.risk_difference,
                           q_normalize=self.q_normalize, expl_decay_steps=self.expl_decay_steps, replay=self.replay)


class LearnerService:
    """The learner's loop on an open node (role "learner"); :meth:`run_once` is one pass."""

    def __init__(self, cfg: LearnerConfig, node: Node) -> None:
        import torch

        import hiril.agents  # noqa: F401 - import before READY, not on the first transition

        torch.set_num_threads(cfg.threads)
        self.cfg, self.node, self.keys = cfg, node, node.keys
        self.state = LearnerState(cfg.run_dir, cfg.algo, cfg.train_config().agent_config(), cfg.replay, config=cfg)
        self.counter = RejectionCounter()
        self.gates: set[str] = set()
        self.presence = node.watch_alive("gate")
        self.tq = node.subscribe(self.keys.transitions_all, capacity=65536)
        self.dec = Decoder(TransitionMessage, counter=self.counter, is_known_sender=self.gates.__contains__)
        self.blob_q = node.serve(self.keys.weights_blob)
        self.metrics = MetricsTicker(node, cfg.metrics_every_s)
        self._blob: bytes | None = None
        self._meta: WeightsMeta | None = None
        self._debt = 0.0
        self._since_publish = 0
        self._next_ckpt = time.monotonic() + cfg.checkpoint_every_s
        self._next_meta = time.monotonic() + 2.0
        self._stats: dict[str, list[float]] = {}
        if self.state.agent is not None:  # restarted: publish past every version a gate may have used
            self.state.weight_version = max(self.state.weight_version, self.state.max_version_seen)
            self._publish_weights()

    # -- weights -----------------------------------------------------------------------
    def _publish_weights(self, bump: bool = True) -> None:
        st = self.state
        st.agent.env_steps = max(st.agent.env_steps, st.received)  # drives the gate's Eq. (21) schedule
        if bump:
            st.weight_version += 1
        self._blob = encode_policy(st.agent.policy_state())
        self._meta = WeightsMeta(sender=self.node.ident, version=st.weight_version, sha256=sha256(self._blob),
                                 nbytes=len(self._blob), learner_step=st.agent.n_updates, t_ns=time.time_ns())
        self.node.publish(self.keys.weights_meta, self._meta)
        log.info("published weights version %d after %d updates", st.weight_version, st.agent.n_updates)

    def _serve_blob(self) -> None:
        while (q := self.blob_q.try_recv()) is not None:
            with q:
                if self._blob is not None:
                    q.reply(q.key_expr, self._blob)

    # -- transitions ---------------------------------------------------------------------
    def _take(self, payload: bytes, key: str) -> int:
        msg = self.dec.decode(payload, key=key)
        if isinstance(msg, Rejected):
            return 0
        if msg.worker != self.keys.chunk(key, 1):
            self.counter.add(Rejected(Reject.SENDER_MISMATCH,
                                      f"worker {msg.worker!r} on the key of {self.keys.chunk(key, 1)!r}",
                                      key, msg.sender))
            return 0
        if self.state.is_duplicate(msg):  # a gate re-sent it after this learner restarted: logged already
            self.state.duplicates += 1
            return 0
        self.state.log.append(payload)  # durable before it counts as delivered (ARCHITECTURE §7)
        if isinstance(msg, EpisodeAbort):
            self.state.abort(msg)
            return 0
        self.state.add(msg)
        return 1

    def _update(self) -> None:
        st, cfg = self.state, self.cfg
        n = int(min(self._debt, cfg.max_updates_per_pass))
        for _ in range(n):
            stats = st.agent.update(st.replay).to_dict()
            for k, v in stats.items():
                if v is not None:
                    self._stats.setdefault(k, []).append(float(v))
            self._since_publish += 1
            if self._since_publish >= cfg.publish_every:
                self._since_publish = 0
                self._publish_weights()
        self._debt -= n

    def run_once(self) -> None:
        for item in self.presence.drain():  # a gate that has left stays known: its last transitions still count
            if item.kind == "put":
                self.gates.add(item.key.rsplit("/", 1)[-1])
        self._serve_blob()
        first = self.tq.get(timeout=0.005 if self._debt < 1 else 0.0)
        new = 0
        for item in ([first] if first else []) + self.tq.drain():
            new += self._take(item.payload, item.key)
        st = self.state
        if new and self.cfg.train and st.received >= self.cfg.learning_starts:
            self._debt += new * self.cfg.updates_per_step
        if self._debt >= 1 and self.cfg.train:
            self._update()
        self._serve_blob()
        if self._meta is not None and time.monotonic() >= self._next_meta:  # for gates that (re)started since
            self._next_meta = time.monotonic() + 2.0
            self.node.publish(self.keys.weights_meta, self._meta)
        if self.metrics.due():
            self._flush()
        if time.monotonic() >= self._next_ckpt:
            self._next_ckpt = time.monotonic() + self.cfg.checkpoint_every_s
            st.save()

    def values(self) -> dict[str, float]:
        st = self.state
        v = {"learner/received": st.received, "learner/episodes": st.episodes_done, "learner/aborts": st.aborts,
             "learner/episodes_cut": st.cut_episodes, "learner/duplicates": st.duplicates,
             "learner/log_records": st.log.records, "weights/version": st.weight_version,
             "train/updates": st.agent.n_updates if st.agent is not None else 0,
             "replay/size": len(st.replay) if st.replay is not None else 0,
             "replay/human": st.replay.n_human if st.replay is not None else 0, **self.counter.as_metrics()}
        v.update({f"learner/from/{k}": n for k, n in st.label_counts.items()})
        return v

    def _flush(self) -> None:
        rec: dict[str, Any] = {k: float(np.mean(x)) for k, x in self._stats.items()}
        self._stats.clear()
        values = self.values()
        if rec:
            self.state.rundir.append("train_stats.jsonl", {**rec, **values, "t": time.time()})
        self.metrics.publish({**values, **rec}, int(values["learner/received"]))  # rec keys are train/... already

    def close(self, drain_s: float = 2.0) -> None:
        """Leave, take what is still on its way, then checkpoint. The token goes first: from then
        on the gate holds what it finishes (for the next learner) instead of sending it here, and
        what it had sent before is taken and logged until DRAIN_QUIET_S pass without any
        (at most ``drain_s``). Without this a stopped learner lost what arrived while it saved its
        checkpoint, which a gate that dies too can no longer re-send."""
        self.node.withdraw()
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline and (item := self.tq.get(timeout=DRAIN_QUIET_S)) is not None:
            for it in [item, *self.tq.drain()]:
                self._take(it.payload, it.key)
        self._flush()
        self.state.save()
        self.state.close()


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(LearnerConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    stop = stop_on_signals()
    node = connect(cfg, "learner", cfg.learner_id)
    service = None
    try:
        service = LearnerService(cfg, node)
        node.announce()
        announce_ready("learner", node.ident, cfg.zenoh)
        while not stop.is_set():
            service.run_once()
        return 0
    finally:
        if service is not None:
            service.close()
        node.close()


if __name__ == "__main__":
    sys.exit(main())
