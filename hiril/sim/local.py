"""``hiril.sim --inference local``: the worker computes a_RL and DU itself; the gate decides only
when a human may be involved.

The worker holds the gate's agent (built from the spec in the gate's :class:`TauState`, with the
weights the learner publishes, fetched by version as the gate fetches them) and runs
:class:`hiril.gate.decision.Gate` on its own observation (the NumPy mirror, hiril.nets.fast, as
the gate does for a batch). A step whose Eq. (23) says "the policy" and whose previous step the
policy drove is taken at once and shipped as a Transition on ``sim/<worker>/steps`` (the gate
ships it on to the learner with the same hold / re-send / spool rules); nothing waits. A step
that needs a human (DU above tau_risk, within the minimum hold, or right after a station or the
fallback drove) is a *takeover request*: its StepObs carries the proposal, and the worker waits
for the gate's ActionCmd (who drives, a_H, paced), exactly the command of the lockstep design.

The threshold stays the gate's: TauState carries its budget rule's state and, per worker, the
last step it has counted; the worker takes that state and re-applies its own steps the gate has
not counted yet (:meth:`LocalPolicy.rebase`), so one worker decides exactly as the embedded loop
and as ``--inference gate`` do (tests/services/test_parity.py), and several workers share one
budget. A Transition stays in the worker's window until TauState says the gate has taken it;
older than ``republish_s`` it is sent again, and a full window (:data:`MAX_UNACKED`) stops the
worker, as a lockstep worker stops without a gate. With ``--spool-dir`` the window is on disk too
(:class:`Window`): a worker killed with its gate loses none of it.
"""

from __future__ import annotations

import dataclasses
import logging
import struct
import time
from collections import deque
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from hiril.gate.book import Proposal
from hiril.gate.intervention import EpisodeInterventions, InterventionConfig, RiskThreshold
from hiril.metrics import step_info
from hiril.transport.codec import Decoder, Rejected, encode
from hiril.transport.keys import in_shard
from hiril.transport.messages import (
    MAX_BATCH_STEPS,
    ActionCmd,
    Message,
    TauState,
    Transition,
    WeightsMeta,
    obs_to_bytes,
)
from hiril.transport.session import Node
from hiril.transport.translog import TransitionLog, lock_beside, read_records, replace_records

log = logging.getLogger("hiril.sim")

MAX_UNACKED = 512
"""Transitions a worker runs ahead of the gate's acknowledgement before it stops and waits (about
half a second of steps; a lockstep worker stops at one)."""


def _fields(cls: type, d: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in d.items() if k in names}


class LocalPolicy:
    """The gate's agent and takeover rule inside one worker."""

    def __init__(self, node: Node, worker: str, seed: int, obs_shape: tuple[int, ...],
                 gates: set[str]) -> None:
        self.node, self.worker, self.seed, self.obs_shape = node, worker, seed, obs_shape
        self.learners: set[str] = set()
        self.presence = node.watch_alive("learner")
        self.tau_q = node.subscribe(node.keys.tau, capacity=64)
        self.tau_dec = Decoder(TauState, is_known_sender=gates.__contains__)
        from hiril.transport.weights import WeightFollower

        self.weights = WeightFollower(node, Decoder(WeightsMeta, is_known_sender=self.learners.__contains__))
        self.agent: Any = None
        self.gate: Any = None
        self.spec: dict[str, Any] = {}
        self.state: TauState | None = None
        self.uncounted: deque[tuple[int, int, bool]] = deque()  # (episode, step, not the policy's) of own steps
        self.takeovers = EpisodeInterventions(InterventionConfig())
        self.monitor: Any = None  # IARL: the operator's danger judgement, on this worker's scene
        self.infer_ms: deque[float] = deque(maxlen=2000)

    @property
    def ready(self) -> bool:
        return self.gate is not None

    @property
    def hold(self) -> str:
        return self.state.hold if self.state is not None else ""

    @property
    def algo(self) -> str:
        return str(self.spec.get("algo", ""))

    def _entry(self) -> list[int] | None:
        """This worker's [episode, counted, relayed] in the gate's latest TauState, or None."""
        w = self.state.workers.get(self.worker) if self.state is not None else None
        return w if w and len(w) == 3 else None

    def relayed(self) -> tuple[int, int] | None:
        """(episode, step) of this worker's last Transition the gate has taken, or None."""
        w = self._entry()
        return (w[0], w[2]) if w else None

    def listed_in(self) -> int | None:
        """The episode the gate's latest TauState has this worker in; None when it does not list it."""
        w = self._entry()
        return w[0] if w else None

    # -- the gate's spec and state -------------------------------------------------------
    def poll(self) -> bool:
        """Take in liveliness, TauState and weights; True when a TauState arrived."""
        for item in self.presence.drain():
            lid = item.key.rsplit("/", 1)[-1]
            (self.learners.add if item.kind == "put" else self.learners.discard)(lid)
        fresh = False
        for item in self.tau_q.drain():
            msg = self.tau_dec.decode(item.payload, key=item.key)
            if isinstance(msg, Rejected) or not in_shard(msg.shard, self.worker):  # another site's gate
                continue
            if self.gate is None:
                self._build(msg.spec)
            self.state, fresh = msg, True
        if fresh:
            self.rebase()
        self.weights.poll(self.agent)
        return fresh

    def _build(self, spec: dict[str, Any]) -> None:
        from hiril.agents import make_agent
        from hiril.agents.options import AgentOptions
        from hiril.gate.decision import Gate

        self.spec = dict(spec)
        inter = InterventionConfig(**_fields(InterventionConfig, spec.get("intervention", {})))
        opts = AgentOptions(**_fields(AgentOptions, spec.get("agent", {})))
        gate_seed = int(spec.get("seed", 0))
        self.agent = make_agent(self.algo, self.obs_shape, 2, opts.agent_config(self.algo, gate_seed))
        if self.seed != gate_seed:  # the gate's version-0 networks, this worker's own exploration draws
            s = np.random.SeedSequence(self.seed).generate_state(5)
            self.agent.rng_act = np.random.default_rng(int(s[1]))
            self.agent.rng_fast = np.random.default_rng([int(s[3]), 1])
        self.gate = Gate(self.agent, inter, has_operator=self.algo != "td3", seed=self.seed)
        self.takeovers = EpisodeInterventions(inter)
        if self.algo == "iarl":
            from hiril.operators.models import DangerMonitor

            self.monitor = DangerMonitor()
        log.info("local inference: agent %s built from the gate's spec (version-0 seed %d)", self.algo, gate_seed)

    def rebase(self) -> None:
        """The gate's threshold, plus this worker's steps it has not counted yet (in order)."""
        if self.gate is None or self.state is None:
            return
        w = self._entry()
        if w:
            counted = (w[0], w[1])
            while self.uncounted and self.uncounted[0][:2] <= counted:
                self.uncounted.popleft()
        th = RiskThreshold(self.gate.config)
        th.load_state_dict({"log_tau": self.state.log_tau, "steps": self.state.steps})
        if self.uncounted and self.gate.has_operator and self.algo in ("hiril", "hula"):
            th.observe(np.array([h for _, _, h in self.uncounted]))
        self.gate.threshold = th

    @property
    def weight_version(self) -> int:
        """The version of the weights this worker acts with (0: the gate's version-0 networks)."""
        return self.weights.version

    # -- one step ------------------------------------------------------------------------
    def lookahead_model(self, episode: int, road: dict[str, Any], layout: dict[str, Any]) -> Any:
        """The look-ahead's rollout model of this worker's ``episode`` (hiril.gate.intention.Lookahead), from
        its step-0 road and env layout; None when the gate's spec has no look-ahead or the episode cannot
        be rolled (the look-ahead logs why, once per episode)."""
        la = self.gate.lookahead if self.gate is not None else None
        return None if la is None else la.model(self.worker, episode, road, layout)

    def propose(self, obs: np.ndarray, scene: Any, model: Any = None) -> Proposal:
        """a_RL, DU(s, a_RL), Delta (Eq. 21-23 with the minimum hold, and the look-ahead on ``model``,
        :meth:`lookahead_model`; ``ahead``: from it alone) and the weights version."""
        t0 = time.perf_counter()
        wants = (lambda i: self.monitor.wants_control(scene())) if self.algo == "iarl" else None
        d = self.gate.propose(obs[None], explore=bool(self.spec.get("explore", True)), wants_control=wants,
                              holding=np.array([self.takeovers.holding]), models=[model])
        self.infer_ms.append((time.perf_counter() - t0) * 1e3)
        return Proposal.of(d, 0, self.weight_version)

    def settle(self, episode: int, step: int, obs: np.ndarray, a_rl: np.ndarray, du_rl: float, source: str,
               a_h: list[float] | None) -> Any:
        """Gate.settle (Eq. 22, DU(s, a_H), labels, the threshold's count), remembered until the gate counts it."""
        st = self.gate.settle(obs, a_rl, du_rl, source, None if a_h is None else np.asarray(a_h, dtype=np.float32))
        self.uncounted.append((episode, step, source != "rl"))
        return st

    def close(self) -> None:
        self.weights.close()


def make_transition(worker: str, episode: int, step: int, obs: np.ndarray, nxt: np.ndarray, st: Any,
                    reward: float, shaped: float, terminated: bool, truncated: bool, info: dict[str, Any],
                    station: str, version: int, lookahead: bool | None = None) -> Transition:
    """The labelled Eq. (24) tuple of a step the worker settled: the fields the gate's
    hiril.gate.book.make_transition gives a step it settled (``lookahead``: whether the look-ahead
    alone gave it to the operator, None where the look-ahead is off)."""
    o, shape = obs_to_bytes(obs)
    n, _ = obs_to_bytes(nxt)
    human = st.source != "rl"
    action = [float(x) for x in st.action]
    a_h = [float(x) for x in st.a_h] if human else None
    applied = info.get("applied_action")
    if applied and a_h is not None:  # a person's inputs changed within the step: what the ego was driven with
        action = a_h = [float(x) for x in applied]
    return Transition(
        sender=worker, worker=worker, episode=episode, step=step, obs=o, next_obs=n, obs_shape=shape,
        action=action, action_rl=[float(x) for x in st.a_rl], action_h=a_h, reward=float(reward),
        reward_shaped=float(shaped), terminated=bool(terminated), truncated=bool(truncated), du_rl=st.du_rl,
        du_h=st.du_h if human else None, delta=int(st.delta), source=st.source,
        station=station if st.delta else "", weight_version=version, info=step_info(info), t_ns=time.time_ns(),
        lookahead=lookahead)


SPOOL_SLACK = 1024
"""Records beyond the window a spool may hold (acknowledged Transitions, acknowledgement marks)
before it is rewritten to the window alone."""
_ACK = b"\x00ack"  # a spool record "everything up to (episode, step) is acknowledged": this + <qq>
_ACK_AT = struct.Struct("<qq")


class _BatchOut(Message, tag="step_batch"):
    """hiril.transport.messages.StepBatch with its items already encoded (each Transition's bytes as
    the window and the spool keep them): the same MessagePack on the wire, no second encoding."""

    items: list[msgspec.Raw]
    t_ns: int = 0


class Window:
    """This worker's Transitions the gate has not taken yet (encoded once, re-sent in order).

    They go out in batches (:class:`hiril.transport.messages.StepBatch`): :meth:`send` publishes
    once ``batch_steps`` are pending, :meth:`flush_due` once the oldest pending one has waited
    ``batch_s``, :meth:`flush` at once (before a takeover request, after an episode's last step).
    ``batch_steps`` 1 sends each Transition alone, as it is.

    With ``spool`` (``hiril.sim --spool-dir``) every Transition is also appended to that file
    (hiril.transport.translog's records, the bytes that go on the wire) before it is published,
    each acknowledgement as a short mark ("up to episode e, step s"), and the file is rewritten to
    the window alone once SPOOL_SLACK records beyond it have piled up. A worker process killed at
    any moment (SIGKILL, the OOM killer, a container restart) leaves in it every Transition the
    gate had not acknowledged; the next process of the same worker id loads them
    (:attr:`recovered`) and sends them before its first step. Appends are not fsynced: a machine
    that loses power may lose the last ones, as a worker's in-flight steps are. One process per
    spool (a lock beside it)."""

    def __init__(self, node: Node, key: str, republish_s: float, spool: Path | None = None,
                 worker: str = "", batch_steps: int = 1, batch_s: float = 0.0) -> None:
        if not 1 <= batch_steps <= MAX_BATCH_STEPS or batch_s < 0:
            raise ValueError(f"batch_steps must be 1-{MAX_BATCH_STEPS} and batch_s >= 0, got {batch_steps}, {batch_s}")
        self.node, self.key, self.republish_s = node, key, republish_s
        self.worker, self.batch_steps, self.batch_s = worker, batch_steps, batch_s
        self.items: deque[tuple[int, int, bytes]] = deque()
        self.pending = 0  # the newest items, not published yet
        self.pending_since = 0.0
        self.sent_at = 0.0
        self.resent = 0
        self.messages = 0  # messages published (a batch is one)
        self.recovered = 0  # Transitions loaded from the spool at start
        self.spool_path = spool
        self._log: TransitionLog | None = None
        self._lock: Any = None
        self._spooled = 0  # records in the spool file
        if spool is not None:
            self._open_spool(spool, worker)

    def _open_spool(self, path: Path, worker: str) -> None:
        self._lock = lock_beside(path, f"another process of worker {worker!r} holds {path}: stop it, or give "
                                 "this one another --worker-id or --spool-dir")
        if path.exists() and path.stat().st_size > 0:
            dec, bad = Decoder(Transition), 0
            for _, payload in read_records(path):
                if payload.startswith(_ACK):
                    self._pop_upto(_ACK_AT.unpack_from(payload, len(_ACK)))
                    continue
                tr = dec.decode(payload)
                if isinstance(tr, Rejected):
                    bad += 1
                    continue
                if tr.worker != worker:
                    self._lock.close()
                    raise ValueError(f"{path} holds steps of worker {tr.worker!r}, not of {worker!r}: each "
                                     "worker keeps its own spool (its file name has the worker id); move that "
                                     "file back or delete it")
                self.items.append((tr.episode, tr.step, payload))
            self.recovered = len(self.items)
            if bad:
                log.warning("%s: %d unreadable records skipped", path, bad)
        self._rewrite()

    def _rewrite(self) -> None:
        """The spool holds the window, nothing else (a process killed meanwhile leaves the old or the new)."""
        assert self.spool_path is not None
        if self._log is not None:
            self._log.close()
        replace_records(self.spool_path, (data for *_, data in self.items), fsync=False)
        self._log = TransitionLog(self.spool_path, fsync_every=1 << 30)
        self._spooled = len(self.items)

    def __len__(self) -> int:
        return len(self.items)

    def send(self, tr: Transition, flush: bool = False) -> None:
        """Add ``tr`` (to the spool at once); published with the batch it joins, now when ``flush``."""
        data = encode(tr)
        now = time.monotonic()
        if not self.items:
            self.sent_at = now
        self.items.append((tr.episode, tr.step, data))
        if self._log is not None:  # on disk (in the kernel) before it can be lost on the way
            self._log.append(data)
            self._spooled += 1
        if not self.pending:
            self.pending_since = now
        self.pending += 1
        if flush or self.pending >= self.batch_steps:
            self.flush()

    def flush(self) -> None:
        """Publish the pending Transitions (one message)."""
        if self.pending:
            n = len(self.items)
            self._publish([self.items[i][2] for i in range(n - self.pending, n)])
            self.pending = 0

    def flush_due(self) -> None:
        """Publish the pending Transitions once the oldest has waited ``batch_s``."""
        if self.pending and time.monotonic() - self.pending_since >= self.batch_s:
            self.flush()

    def _publish(self, datas: list[bytes]) -> None:
        for i in range(0, len(datas), MAX_BATCH_STEPS):
            chunk = datas[i:i + MAX_BATCH_STEPS]
            payload = chunk[0] if len(chunk) == 1 else encode(_BatchOut(
                sender=self.worker, items=[msgspec.Raw(d) for d in chunk], t_ns=time.time_ns()))
            self.node.publish(self.key, payload, express=False)
            self.messages += 1

    def _pop_upto(self, upto: tuple[int, int]) -> int:
        n = len(self.items)
        while self.items and self.items[0][:2] <= upto:
            self.items.popleft()
        self.pending = min(self.pending, len(self.items))
        return n - len(self.items)

    def _acked(self, upto: tuple[int, int]) -> None:
        """The spool learns what the window dropped: a mark, or a rewrite once SPOOL_SLACK piled up."""
        if self._log is None:
            return
        if self._spooled + 1 - len(self.items) >= SPOOL_SLACK:
            self._rewrite()
        else:
            self._log.append(_ACK + _ACK_AT.pack(*upto))
            self._spooled += 1

    def ack(self, upto: tuple[int, int] | None) -> None:
        """The gate has taken every Transition up to (episode, step)."""
        if upto is not None and self._pop_upto(upto):
            self.sent_at = time.monotonic()
            self._acked(upto)

    def drop_before(self, episode: int) -> int:
        """Forget the Transitions of episodes before ``episode`` (the gate reset the worker past them)."""
        n = self._pop_upto((episode, -1))
        if n:
            self._acked((episode, -1))
        return n

    def clear(self) -> int:
        """Forget every Transition (the spool too); how many there were."""
        n = len(self.items)
        self.items.clear()
        self.pending = 0
        if self._log is not None:
            self._rewrite()
        return n

    def resend_due(self, now: bool = False) -> None:
        """Send the whole window again, oldest first, when its oldest has waited republish_s (or
        ``now``): a gate that started later, or lost them, takes them; the learner drops what it has
        logged."""
        if self.items and (now or time.monotonic() - self.sent_at > self.republish_s):
            self._publish([data for *_, data in self.items])
            self.resent += len(self.items) - self.pending
            self.pending = 0
            self.sent_at = time.monotonic()

    def close(self) -> None:
        """Close the spool; what is unacknowledged stays in it for the worker's next process."""
        if self._log is not None:
            self._log.close()
            self._log = None
        if self._lock is not None:
            self._lock.close()
            self._lock = None


def decode_cmd(dec: Decoder, item: Any) -> ActionCmd | None:
    cmd = dec.decode(item.payload, key=item.key)
    return None if isinstance(cmd, Rejected) else cmd


__all__ = ["LocalPolicy", "Window", "make_transition", "MAX_UNACKED", "SPOOL_SLACK", "decode_cmd"]
