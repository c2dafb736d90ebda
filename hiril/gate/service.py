"""``python -m hiril.gate``: the risk gate of a distributed run.

    python -m hiril.gate --zenoh tcp/HOST:7447 --run default --algo hiril --tau-risk 1.0

Every loop it takes in the workers' StepObs, computes a_RL and DU(s, a_RL) for all
workers waiting for an action in ONE batched call (:class:`hiril.gate.decision.Gate`, the
object the embedded trainer uses), decides takeovers by Eq. (23), arbitrates the
operator stations (:class:`hiril.gate.desk.StationDesk`), answers each worker with
an ActionCmd (a_RL, the lease holder's a_H, or the safe fallback; Eq. (22)), and ships
each completed step as a labelled Transition (Eq. (24), onset shaping Eq. (25)) to the
learner. A worker that waits for a station never blocks the others: waiting is a
state of that worker's book, not a wait in the loop.

Weights: starts from the same seeded initial networks as the learner (version 0) and
loads each newer version the learner announces (fetched on a background thread).
Simulated stations (StationStatus kind != "human") answer each step: the gate waits
for their input computed for the worker's current step (OperatorInput.step); a person's
console drives at wall-clock pace with its latest input (ActionCmd.paced).

Shards: ``--workers 'siteA-*' --stations 'siteA-*'`` make this gate serve only the workers and
stations whose ids start with ``siteA-`` (hiril.transport.keys.ShardKeys: its subscriptions select
them by id, liveliness tokens of others are ignored, its Roster lists only its own), so that
several gates of one run, one per site, share the one learner (docs/capacity.md).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from hiril.gate.arbitration import Arbiter, Granted, Source
from hiril.gate.book import InFlight, Proposal, WorkerBook, make_transition
from hiril.gate.config import GateConfig
from hiril.gate.decision import takeover_reason
from hiril.gate.desk import StationDesk
from hiril.gate.intervention import load_threshold
from hiril.gate.local import LocalInference
from hiril.gate.shipper import TransitionShipper
from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter
from hiril.transport.keys import SHARD_ALL, ShardKeys
from hiril.transport.messages import (
    ActionCmd,
    EpisodeAbort,
    Intention,
    LearnerProgress,
    StepBatch,
    StepObs,
    StepsMessage,
    WeightsMeta,
    obs_from_bytes,
)
from hiril.transport.service import (
    MetricsTicker,
    announce_ready,
    connect,
    default_id,
    parse_cli,
    setup_logging,
    stop_on_signals,
)
from hiril.transport.session import Node
from hiril.transport.weights import WeightFollower

log = logging.getLogger("hiril.gate")

def load_next_episodes(path: Path | None) -> dict[str, int]:
    """Per worker, the lowest episode number a new gate may hand out, as :func:`save_next_episodes` kept
    it ({} when absent)."""
    if path is None or not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, int) and v >= 0
                                                 for k, v in data.items()):
            raise ValueError("not an object of worker -> episode number >= 0")
    except ValueError as exc:
        raise ValueError(f"{path}: cannot read the workers' episode numbers ({exc}); it is written by the gate "
                         "(atomically), so fix or delete it (deleting it lets a worker restarted with this gate "
                         "reuse episode numbers)") from None
    log.info("loaded the next episode numbers of %d worker(s) from %s", len(data), path)
    return data


def save_next_episodes(path: Path, numbers: dict[str, int]) -> None:
    """Write ``numbers`` to ``path`` atomically (a temporary file renamed over it)."""
    _write_json(path, numbers)


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_text(json.dumps(data, sort_keys=True))
    os.replace(tmp, path)


THRESHOLD_SAVE_S = 2.0
"""How often the gate writes its threshold's state to --hold-dir (and at exit)."""


class GateService(LocalInference):
    """The gate's state and loop on an open node (role "gate"); :meth:`run_once` is one pass."""

    def __init__(self, cfg: GateConfig, node: Node) -> None:
        import torch

        import hiril.agents  # noqa: F401 - import before READY, not on the first StepObs
        from hiril.env.scene import Scene
        from hiril.operators.models import DangerMonitor

        torch.set_num_threads(cfg.threads)
        if cfg.intention_steps > 0 and cfg.intention_compiled:  # before READY, not on a served worker's step:
            from hiril.gate import compiled  # the compile (seconds, once per install) or numba's cache (~0.1 s)

            log.debug("the compiled intention loop ready in %.2f s", compiled.warm_up())
        self.cfg, self.node, self.keys = cfg, node, node.keys
        self.counter = RejectionCounter()
        self.shard = ShardKeys(self.keys, cfg.workers, cfg.stations)
        self.desk = StationDesk(node, Arbiter(cfg.arbitration(), time.monotonic), self.counter,
                                tau=cfg.intervention.tau_risk, shard=self.shard)
        if cfg.workers != SHARD_ALL and cfg.stations == SHARD_ALL and cfg.algo != "td3":
            log.warning("this gate serves the workers %r but arbitrates every station (--stations '*'): the run's "
                        "other gates do too, and a station two gates lease at once holds two workers; give each "
                        "gate its own stations (--stations 'siteA-*')", cfg.workers)
        self.alive: dict[str, set[str]] = {"sim": set(), "learner": set()}
        self.presence = node.watch_alive(None)  # every token: another shard's workers are skipped in _presence
        self.obs_q = node.subscribe(self.shard.obs, capacity=4096)
        # Local workers' Transitions into the same queue: in the order the worker put them among its StepObs.
        node.subscribe(self.shard.steps, into=self.obs_q)
        self.progress_q = node.subscribe(self.keys.learner_progress, capacity=256)
        self.progress_dec = Decoder(LearnerProgress, counter=self.counter,
                                    is_known_sender=self.alive["learner"].__contains__)
        self.progress: LearnerProgress | None = None  # the learner's latest (update-to-data rate limit)
        self._progress_at = 0.0
        self._held_since: float | None = None
        self.held_s = 0.0  # seconds the rate limit held the policy's steps
        self.obs_dec = Decoder(StepObs, counter=self.counter, is_known_sender=self.alive["sim"].__contains__)
        self.steps_dec = Decoder(StepsMessage, counter=self.counter, is_known_sender=self.alive["sim"].__contains__)
        self.weights = WeightFollower(node, Decoder(WeightsMeta, counter=self.counter,
                                                    is_known_sender=self.alive["learner"].__contains__))
        self.metrics = MetricsTicker(node, cfg.metrics_every_s, cfg.router_lost_warn_s)
        self.books: dict[str, WorkerBook] = {}
        self._episodes_file = cfg.hold_dir / f"episodes-{cfg.run}.json" if cfg.hold_dir is not None else None
        # Per worker, one past the highest episode number this run's gates have started: kept in --hold-dir
        # at every reset, so a next gate never hands a restarted worker a number the learner may have logged
        # (a number whose episode delivered nothing is skipped then, which is harmless).
        self._reserved: dict[str, int] = load_next_episodes(self._episodes_file)
        # The takeover threshold's state (the budget rule's log tau and the steps it counted), kept in
        # --hold-dir every THRESHOLD_SAVE_S and at exit, so that a restarted gate goes on where the last
        # one was instead of from --tau-risk and the budget's start; hiril.evaluate --operator reads it.
        self._threshold_file = cfg.hold_dir / f"threshold-{cfg.run}.json" if cfg.hold_dir is not None else None
        self._threshold_state = load_threshold(self._threshold_file)  # and after each write, what it holds
        self._next_threshold_save = 0.0
        self.next_episode: dict[str, int] = dict(self._reserved)
        # The numbers the gate before this one kept, until this gate first meets each worker: the last
        # episode it handed out (one below) may still be running (hiril.gate.local keeps it going), or
        # be about to start (LocalInference._handed_before: the worker runs it, no number is skipped).
        self._inherited: dict[str, int] = dict(self._reserved)
        self.monitors: dict[str, Any] = {}
        self._monitor_cls, self._scene_cls = DangerMonitor, Scene
        self.agent: Any = None
        self.gate: Any = None
        self._next_roster = 0.0
        self.counts = {"transitions": 0, "human": 0, "fallback": 0, "rl": 0, "aborts": 0, "batches": 0,
                       "batched_rows": 0, "weight_loads": 0, "input_updates": 0, "local_steps": 0,
                       "recovered": 0, "lookahead": 0}
        self.decide_ms: deque[float] = deque(maxlen=2000)  # the latest samples, for percentiles
        self.handoff_ms: deque[float] = deque(maxlen=2000)
        self.turnaround_ms: deque[float] = deque(maxlen=2000)  # StepObs received -> its ActionCmd out
        self.intention_ms: deque[float] = deque(maxlen=2000)  # one intention (rollout + its DU), hiril.gate.intention
        # The same two on this thread's CPU clock: what they cost the gate, without the time the OS gave
        # other processes meanwhile (on a loaded machine the wall-clock figures mostly measure that).
        self.intention_cpu_ms: deque[float] = deque(maxlen=2000)
        self.decide_cpu_ms: deque[float] = deque(maxlen=2000)
        self.planner: Any = None  # hiril.gate.intention.IntentionPlanner, once the agent exists (None: off)
        self._intention_refused: dict[str, int] = {}  # worker -> episode whose refusal was logged
        self._recv_at: dict[str, float] = {}  # worker -> monotonic receipt time of the StepObs it waits on
        self._granted_at: dict[str, float] = {}  # worker -> perf_counter() of its LeaseGrant
        self._outbox: list[tuple[str, Any]] = []  # transitions completed this pass, in order
        self.shipper = TransitionShipper(
            node.publish, cfg.hold_mb, cfg.hold_grace_s, cfg.resend_s,
            spool=cfg.hold_dir / f"held-{cfg.run}.log" if cfg.hold_dir is not None else None,
            key_of=lambda msg: self.keys.transitions(msg.worker))

    # -- agent ---------------------------------------------------------------------------
    def _ensure_agent(self, obs_shape: tuple[int, ...]) -> None:
        if self.agent is not None:
            return
        from hiril.agents import make_agent
        from hiril.gate.decision import Gate

        self.agent = make_agent(self.cfg.algo, obs_shape, 2, self.cfg.agent_config())
        self.gate = Gate(self.agent, self.cfg.intervention, has_operator=self.cfg.algo != "td3", seed=self.cfg.seed)
        log.info("agent %s built for observations %s (weights version 0)", self.cfg.algo, obs_shape)
        if self._threshold_state is not None:
            self.gate.threshold.load_state_dict(self._threshold_state)
            self._threshold_state = self.gate.threshold.state_dict()  # as _save_threshold compares it
            log.info("takeover threshold goes on from %s: tau %.4g after %d steps", self._threshold_file,
                     self.gate.threshold.tau, self.gate.threshold.steps)
        if self.cfg.intention_steps > 0:
            from hiril.gate.intention import IntentionPlanner

            self.planner = IntentionPlanner(self.agent, self.cfg.intention_steps, self.cfg.intention_every,
                                            self.cfg.intention_du_points, seed=self.cfg.seed,
                                            compiled=self.cfg.intention_compiled)

    @property
    def weight_version(self) -> int:
        """The version of the weights the gate's agent holds (0: its own initial networks)."""
        return self.weights.version

    def _load_weights(self) -> None:
        self.counts["weight_loads"] += self.weights.poll(self.agent)

    # -- workers -------------------------------------------------------------------------
    def _send(self, book: WorkerBook, cmd: ActionCmd) -> None:
        self.node.publish(self.keys.cmd(book.worker), cmd)

    def _reserve(self, w: str, episode: int) -> None:
        """``w`` is about to run ``episode``: keep one past it in --hold-dir (see ``_reserved``)."""
        if self._episodes_file is not None and self._reserved.get(w, 0) <= episode:
            self._reserved[w] = episode + 1
            save_next_episodes(self._episodes_file, self._reserved)

    def _reset(self, book: WorkerBook, episode: int) -> None:
        self._reserve(book.worker, episode)
        book.start_episode(episode)
        book.seq += 1
        self._send(book, ActionCmd(sender=self.node.ident, episode=episode, step=0, seq=book.seq, action=[0.0, 0.0],
                                   reset=True, weight_version=self.weight_version, t_ns=time.time_ns()))

    def _on_obs(self, msg: StepObs, t_recv: float) -> None:
        w = msg.sender
        self._recv_at[w] = t_recv
        obs = obs_from_bytes(msg.obs, msg.obs_shape).copy()  # writable: torch warns on read-only buffers
        self._ensure_agent(tuple(msg.obs_shape))
        if obs.shape != self.agent.obs_shape:
            self.counter.add(Rejected(Reject.BAD_SHAPE, f"obs shape {list(obs.shape)}, the agent takes "
                                      f"{list(self.agent.obs_shape)}", self.keys.obs(w), w))
            return
        if msg.local:
            self._on_local_obs(msg, obs)
            return
        book = self.books.get(w)
        if book is None:
            # A worker met mid-episode (this gate restarted) starts over at its next episode number;
            # one at the start of an episode no gate has moved it past runs that one.
            nxt = max(self.next_episode.get(w, 0), msg.episode + (1 if msg.step > 0 else 0))
            start_here = msg.step == 0 and (msg.episode >= nxt or self._handed_before(w, msg))
            self._inherited.pop(w, None)
            book = self.books[w] = WorkerBook(w, nxt, self.cfg.intervention)
            log.info("worker %s joined (at episode %d step %d)", w, msg.episode, msg.step)
            if start_here:
                self._reserve(w, msg.episode)
                book.episode = msg.episode
                book.take_obs(msg, obs)
            else:
                self._reset(book, nxt)
            return
        if book.state == "resetting":
            if msg.episode == book.episode and msg.step == 0:
                book.take_obs(msg, obs)
            elif time.monotonic() - book.reset_sent > 1.0:
                self._reset(book, book.episode)
        elif book.answers(msg):
            self._complete(book, msg, obs)
        elif book.is_repeat_of_inflight(msg):
            f = book.inflight
            assert f is not None
            if time.monotonic() - f.sent > 0.5:  # the command may have been lost: send it again
                self._send(book, self._cmd(book, f))

    def _complete(self, book: WorkerBook, msg: StepObs, obs: np.ndarray) -> None:
        tr = make_transition(self.node.ident, book, msg)
        self.desk.workload.step(book.worker, tr.station if tr.source == "human" else "",  # per-station outcomes
                                bool(msg.info.get("collision")), msg.terminated or msg.truncated,
                                bool(msg.info.get("success")))
        # Published after this pass's commands went out (_flush): the learner is not on the step's critical path.
        self._outbox.append((self.keys.transitions(book.worker), tr))
        book.delivered += 1
        self.counts["transitions"] += 1
        self.counts[tr.source] += 1
        if msg.terminated or msg.truncated:
            self.desk.release(book.worker)
            self.next_episode[book.worker] = book.episode + 1
            if book.worker in self.monitors:
                self.monitors[book.worker].reset()
            self._reset(book, book.episode + 1)
        else:
            book.take_obs(msg, obs)

    def _worker_gone(self, w: str, how: str = "left") -> None:
        book = self.books.pop(w, None)
        self._recv_at.pop(w, None)
        self.desk.release(w)
        self.desk.workload.worker_gone(w)
        if book is None:
            return
        self._flush()  # this worker's finished transitions go out before its abort
        if book.delivered > 0:  # no transition of this episode went out: nothing to end, the number is reused
            self.shipper.deliver([(self.keys.transitions(w), EpisodeAbort(
                sender=self.node.ident, worker=w, episode=book.episode, steps=book.delivered, t_ns=time.time_ns()))])
            self.next_episode[w] = book.episode + 1
            self.counts["aborts"] += 1
        log.warning("worker %s %s during episode %d after %d steps: episode ends truncated",
                    w, how, book.episode, book.delivered)

    def _take_obs(self, items: list[Any]) -> None:
        if items:
            self._presence()  # a new worker's token may have come in while we waited
        for item in items:
            if item.key.endswith("/steps"):  # a local worker's Transitions, one or a batch (hiril.gate.local)
                msg = self.steps_dec.decode(item.payload, key=item.key, expected_sender=self.keys.chunk(item.key, 1))
                if isinstance(msg, StepBatch):
                    for tr in msg.items:
                        self._on_step(tr)
                elif not isinstance(msg, Rejected):
                    self._on_step(msg)
                continue
            msg = self.obs_dec.decode(item.payload, key=item.key, expected_sender=self.keys.chunk(item.key, 1))
            if not isinstance(msg, Rejected):
                self._on_obs(msg, item.t_recv)

    def _gather(self) -> None:
        """Batching window: wait briefly for workers whose StepObs is about to arrive."""
        window = self.cfg.batch_window_ms / 1e3
        if window <= 0:
            return
        deadline = time.monotonic() + window
        while any(b.state == "decide" and b.proposal is None for b in self.books.values()):
            now = time.monotonic()
            due = [b for b in self.books.values() if b.state == "inflight" and b.inflight is not None
                   and now - b.inflight.sent < window]
            if not due or now >= deadline:
                return
            item = self.obs_q.get(timeout=deadline - now, spin_s=deadline - now if self.cfg.spin_us else 0.0)
            if item is None:
                return
            self._take_obs([item] + self.obs_q.drain())

    # -- decisions ---------------------------------------------------------------------
    def _take_progress(self) -> None:
        for item in self.progress_q.drain():
            msg = self.progress_dec.decode(item.payload, key=item.key)
            if not isinstance(msg, Rejected):
                self.progress, self._progress_at = msg, time.monotonic()
                self.shipper.run_done = msg.done

    def _holding_back(self) -> str | None:
        """Why the policy's steps wait now: "done" (the run reached its episodes), "utd" (the
        learner's updates are behind by more than its --utd-slack), or None. A learner that has
        gone quiet (10 s: longer than its periodic evaluation) or left holds nothing: the shipper
        keeps its transitions meanwhile."""
        p = self.progress
        if p is not None and p.done:
            return "done"  # until a learner says otherwise (one restarted with a higher --episodes)
        if p is None or not self.alive["learner"] or time.monotonic() - self._progress_at > 10.0:
            return None
        return "utd" if p.limit else None

    def _paced_by_person(self, book: WorkerBook) -> bool:
        c = self.desk.control(book.worker)
        return c.source is Source.HUMAN and self.desk.kind(c.station) == "human"

    def _propose(self) -> None:
        todo = [b for b in self.books.values() if b.state == "decide" and b.proposal is None]
        held = self._holding_back() if todo else None
        if held == "done":
            todo = []
        elif held == "utd":  # the rate limiter: a person's paced steps go on, the policy's wait
            todo = [b for b in todo if self._paced_by_person(b)]
        now = time.monotonic()
        if held and self._held_since is None:
            self._held_since = now
        elif not held and self._held_since is not None:
            self.held_s += now - self._held_since
            self._held_since = None
        if not todo:
            return
        t0, c0 = time.perf_counter(), time.thread_time()
        obs = np.stack([b.obs for b in todo])  # [B, *obs_shape]
        def wants(i: int) -> bool:  # IARL: the operator's own danger judgement on the scene
            mon = self.monitors.setdefault(todo[i].worker, self._monitor_cls())
            return mon.wants_control(self._scene_cls.from_dict(todo[i].scene_dict()))
        d = self.gate.propose(obs, explore=self.cfg.explore,  # one batched call, Eq. (21)-(23)
                              wants_control=wants if self.cfg.algo == "iarl" else None,
                              holding=np.array([b.takeovers.holding for b in todo]),  # the minimum hold
                              models=self._lookahead_models(todo))
        for i, b in enumerate(todo):
            b.proposal = Proposal.of(d, i, self.weight_version)
        self.decide_ms.append((time.perf_counter() - t0) * 1e3)
        self.decide_cpu_ms.append((time.thread_time() - c0) * 1e3)
        self.counts["batches"] += 1
        self.counts["batched_rows"] += len(todo)
        if d.ahead is not None:  # steps given to a station by the look-ahead alone
            self.counts["lookahead"] += int(d.ahead.sum())

    def _lookahead_models(self, todo: list[WorkerBook]) -> list[Any] | None:
        """Each row's episode rollout model for the look-ahead (hiril.gate.intention.Lookahead), from its
        worker's step-0 scene; None when the look-ahead is off. A worker whose episode cannot be rolled
        (a BEV observation, no step-0 scene seen since a gate restart) is not looked ahead (the
        look-ahead logs why, once per episode)."""
        la = self.gate.lookahead
        return None if la is None else [la.model(b.worker, b.episode, b.road, b.env) for b in todo]

    def _cmd(self, book: WorkerBook, f: InFlight) -> ActionCmd:
        # Wall-clock pace while a person holds the worker: their input, or the fallback of a released dead-man.
        holder = self.desk.arbiter.holder(book.worker)
        paced = (f.source == "human" and self.desk.kind(f.station) == "human") or (
            f.source == "fallback" and holder is not None and self.desk.kind(holder[0]) == "human")
        # Stations (and IARL's danger monitor) need the scene of every step while a human is involved.
        scene = (self.cfg.algo == "iarl" or self.desk.control(book.worker).source is not Source.RL
                 or self._intention_soon(book))
        return ActionCmd(sender=self.node.ident, episode=book.episode, step=f.step, seq=f.seq, action=f.action,
                         source=f.source, station=f.station,  # type: ignore[arg-type]
                         epoch=0 if f.source != "human" else self._epoch(book),
                         weight_version=f.weight_version, paced=paced, scene=scene, t_ns=time.time_ns())

    def _epoch(self, book: WorkerBook) -> int:
        h = self.desk.arbiter.holder(book.worker)
        return h[1] if h else 0

    def _act(self, book: WorkerBook) -> None:
        p, w = book.proposal, book.worker
        assert p is not None and book.obs_msg is not None
        if p.delta:
            self._note(self.desk.request(w, p.du_rl, takeover_reason(self.cfg.algo, p.ahead)))
        elif self.desk.control(w).source is not Source.RL:
            self.desk.release(w)  # risk back under tau (rule 7)
        c = self.desk.control(w)
        if c.source is Source.WAITING:
            return
        if c.source is Source.HUMAN and self.desk.kind(c.station) != "human":
            li = self.desk.last_input.get(c.station)
            if li is None or li.worker != w or li.epoch != c.epoch or li.step != book.step:
                return  # a simulated station answers each step: wait for its input for this one
        c = self.desk.decide(w)  # counted in human/* stats
        source = c.source.value  # "rl" | "human" | "fallback" (hiril.gate.decision.SOURCES)
        st = self.gate.settle(book.obs, p.a_rl, p.du_rl, source, c.action)  # Eq. (22), labels, the budget
        self.desk.tau = self.gate.tau_risk
        book.counted = book.step  # a local worker's request: counted now (hiril.gate.local)
        a_rl = [float(x) for x in st.a_rl]
        a_h = [float(x) for x in st.a_h] if source != "rl" else None
        du_h = st.du_h if source != "rl" else None
        delta, action = int(st.delta), [float(x) for x in st.action]
        book.seq += 1
        f = InFlight(seq=book.seq, step=book.step, obs=book.obs_msg.obs, obs_shape=list(book.obs_msg.obs_shape),
                     action=action, a_rl=a_rl, a_h=a_h, du_rl=st.du_rl, du_h=du_h, delta=delta,
                     source=source, station=c.station if delta else "", weight_version=p.weight_version,
                     lookahead=p.ahead if self.gate.lookahead is not None else None)
        book.inflight, book.state = f, "inflight"
        cmd = self._cmd(book, f)
        f.paced, f.forwarded = cmd.paced and c.source is Source.HUMAN, list(action)
        self._send(book, cmd)
        t_recv = self._recv_at.pop(w, None)
        if t_recv is not None and c.source is Source.RL:
            self.turnaround_ms.append((time.monotonic() - t_recv) * 1e3)
        t_grant = self._granted_at.pop(w, None)
        if t_grant is not None and delta:  # handoff: takeover decision -> the station's action goes out
            self.handoff_ms.append((time.perf_counter() - t_grant) * 1e3)

    def _forward_inputs(self) -> None:
        """Late binding: a person's input that changed since their paced step's command went out
        is sent on at once as an ActionCmd update; the worker applies it from its arrival on."""
        for book in self.books.values():
            f = book.inflight
            if book.state != "inflight" or f is None or not f.paced:
                continue
            li = self.desk.last_input.get(f.station)
            epoch = self._epoch(book)
            if li is None or li.worker != book.worker or li.epoch != epoch or not li.active:
                continue
            if list(li.action) == f.forwarded:
                continue
            f.forwarded = [float(x) for x in li.action]
            self._send(book, ActionCmd(sender=self.node.ident, episode=book.episode, step=f.step, seq=f.seq,
                                       action=f.forwarded, source="human", station=f.station, epoch=epoch,
                                       weight_version=f.weight_version, paced=True, scene=True, update=True,
                                       t_ns=time.time_ns()))
            self.counts["input_updates"] += 1

    # -- the intention: a view for the operator, computed after the commands went out ------------
    def _intention_soon(self, book: WorkerBook) -> bool:
        """A watched worker the policy drives at simulation speed is due an intention: ask for the
        scene of its next step, so that a console draws that scene and the intention rolled from it."""
        return (self.planner is not None and book.worker in self.desk.watched()
                and time.monotonic() - book.intention_at >= 1.0 / self.cfg.intention_hz)

    def _intend(self) -> None:
        """The Intention of each watched worker with a fresh proposal (hiril.gate.intention): every
        step of a worker a person paces or that waits for a station, else at most --intention-hz,
        on a step whose StepObs carries its scene."""
        if self.planner is None:
            return
        watched = self.desk.watched()
        now = time.monotonic()
        for b in self.books.values():
            p, msg = b.proposal, b.obs_msg
            if b.worker not in watched or p is None or msg is None or (b.episode, b.step) == b.intention_step:
                continue
            holder = self.desk.arbiter.holder(b.worker)  # a person's lease: the worker is paced
            every_step = (self.desk.control(b.worker).source is Source.WAITING
                          or (holder is not None and self.desk.kind(holder[0]) == "human"))
            if not every_step and ("ego" not in msg.scene or now - b.intention_at < 1.0 / self.cfg.intention_hz):
                continue
            t0, c0 = time.perf_counter(), time.thread_time()
            it = self.planner.plan(b.worker, b.episode, b.road, b.env, b.obs, p.a_rl, p.du_rl)
            b.intention_step, b.intention_at = (b.episode, b.step), now
            if it is None:
                if b.worker in self.planner.refused and self._intention_refused.get(b.worker) != b.episode:
                    self._intention_refused[b.worker] = b.episode
                    log.info("no intention for %s episode %d: %s", b.worker, b.episode, self.planner.refused[b.worker])
                continue
            self.intention_ms.append((time.perf_counter() - t0) * 1e3)
            self.intention_cpu_ms.append((time.thread_time() - c0) * 1e3)
            self.node.publish(self.keys.intention(b.worker), Intention(
                sender=self.node.ident, worker=b.worker, episode=b.episode, step=b.step, dt=it.dt, path=it.path,
                du=it.du, du_at=it.du_at, tau=float(self.gate.tau_risk), every=it.every, end=it.end,
                weight_version=p.weight_version, t_ns=time.time_ns()), block=False)

    def _flush(self) -> None:
        """Publish the transitions completed so far (after the commands that were due)."""
        out, self._outbox = self._outbox, []
        self.shipper.deliver(out)


    def _note(self, events: list[Any]) -> None:
        for e in events:
            if isinstance(e, Granted):
                self._granted_at[e.worker] = time.perf_counter()

    # -- loop --------------------------------------------------------------------------
    def _presence(self) -> None:
        for item in self.presence.drain():
            try:
                role, ident = self.keys.parse_alive(item.key)
            except ValueError:
                continue
            if role == "sim" and not self.shard.has_worker(ident):
                continue  # another gate's worker
            if role in self.alive:
                (self.alive[role].add if item.kind == "put" else self.alive[role].discard)(ident)
                if role == "learner":
                    self.shipper.learner_alive(bool(self.alive["learner"]))
                if role == "sim" and item.kind == "delete":
                    self._worker_gone(ident)

    def _spin_budget(self) -> float:
        """How long to poll for StepObs (cfg.spin_us after the latest command or reset whose answer is
        due; 0 when none is, or while a person paces the worker)."""
        if not self.cfg.spin_us:
            return 0.0
        since = [b.inflight.sent for b in self.books.values()
                 if b.state == "inflight" and b.inflight is not None and not b.inflight.paced]
        since += [b.reset_sent for b in self.books.values() if b.state == "resetting"]
        return max(0.0, max(since) + self.cfg.spin_us / 1e6 - time.monotonic()) if since else 0.0

    def run_once(self) -> None:
        self._presence()
        self._note(self.desk.poll())
        self._forward_inputs()
        waiting = any(b.state == "decide" for b in self.books.values())
        # While a person drives, look at their input every millisecond (late binding, _forward_inputs).
        paced = any(b.state == "inflight" and b.inflight is not None and b.inflight.paced for b in self.books.values())
        first = self.obs_q.get(timeout=0.001 if paced else 0.002 if waiting else 0.01, spin_s=self._spin_budget())
        self._take_obs(([first] if first else []) + self.obs_q.drain())
        self._gather()
        self._load_weights()
        self._take_progress()
        self._note(self.desk.poll())
        self._forward_inputs()
        self._propose()
        held = self._holding_back()
        for book in list(self.books.values()):
            if book.state == "decide" and book.proposal is not None:
                if book.local and held and (held == "done" or not self._paced_by_person(book)):
                    continue  # the rate limit holds a local worker's request as it holds the policy's steps
                self._act(book)
        self._intend()  # after the commands, while the nets are still in the cache; the transitions can wait
        self._flush()
        self._publish_tau()
        self.shipper.drain()
        now = time.monotonic()
        if now >= self._next_threshold_save:
            self._next_threshold_save = now + THRESHOLD_SAVE_S
            self._save_threshold()
        if now >= self._next_roster:
            self._next_roster = now + self.cfg.roster_every_s
            self.desk.publish_roster(sorted(self.books))
        if self.metrics.due():
            self.metrics.publish(self.values(), self.counts["transitions"])

    def values(self) -> dict[str, float]:
        v: dict[str, float] = {**self.desk.metrics(), "weights/version": self.weight_version,
                               "gate/held": len(self.shipper.held), "gate/workers": len(self.books),
                               "gate/tau": self.desk.tau,
                               "gate/local_workers": sum(b.local for b in self.books.values()),
                               "gate/budget": self.gate.threshold.budget() if self.gate is not None else -1.0,
                               "gate/min_hold_steps": self.cfg.intervention.min_hold_steps,
                               "gate/threshold_budget": float(self.cfg.intervention.threshold == "budget"),
                               "gate/takeover_score_random": float(self.cfg.intervention.takeover_score == "random"),
                               "gate/utd_held_s": self.held_s + (time.monotonic() - self._held_since
                                                                 if self._held_since is not None else 0.0),
                               **{f"gate/{k}": n for k, n in (self.counts | self.shipper.counts).items()}}
        for name, xs in (("decide", self.decide_ms), ("handoff", self.handoff_ms), ("turnaround", self.turnaround_ms),
                         ("intention", self.intention_ms), ("decide_cpu", self.decide_cpu_ms),
                         ("intention_cpu", self.intention_cpu_ms)):
            if xs:
                arr = np.asarray(xs)
                v[f"gate/{name}_ms_p50"], v[f"gate/{name}_ms_p99"] = np.percentile(arr, 50), np.percentile(arr, 99)
                v[f"gate/{name}_n"] = len(xs)  # samples in the window (at most 2000)
        return v

    def _save_threshold(self) -> None:
        """Write the threshold's state to --hold-dir where it changed since the last write (an idle gate
        writes nothing)."""
        if self._threshold_file is None or self.gate is None:
            return
        state = self.gate.threshold.state_dict()
        if state != self._threshold_state:
            _write_json(self._threshold_file, {**state, "tau": self.gate.threshold.tau})
            self._threshold_state = state

    def close(self) -> None:
        self._flush()
        self._save_threshold()
        if self.shipper.held:
            if self.shipper.spool_path is not None:
                log.warning("exiting with %d transitions no learner took (none was alive: it had not come, had "
                            "left, or the run had ended): they stay in %s for the next gate",
                            len(self.shipper.held), self.shipper.spool_path)
            else:
                log.warning("exiting with %d transitions no learner took (none was alive: it had not come, had "
                            "left, or the run had ended): they are lost (--hold-dir keeps them)",
                            len(self.shipper.held))
        self.shipper.close()
        self.weights.close()


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(GateConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    log.info("%s", cfg.lookahead_note)
    stop = stop_on_signals()
    node = connect(cfg, "gate", cfg.gate_id or default_id("gate"))
    service = None
    try:
        try:
            service = GateService(cfg, node)
        except RuntimeError as exc:  # e.g. another gate holds the --hold-dir spool
            log.error("%s", exc)
            return 2
        node.announce()
        announce_ready("gate", node.ident, cfg.zenoh)
        while not stop.is_set():
            service.run_once()
        service.metrics.publish(service.values(), service.counts["transitions"])
        return 0
    finally:
        if service is not None:
            service.close()
        node.close()


if __name__ == "__main__":
    sys.exit(main())
