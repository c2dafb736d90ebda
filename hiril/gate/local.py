"""The gate's side of workers that infer locally (``hiril.sim --inference local``; hiril.sim.local).

Such a worker proposes a_RL and DU itself and sends the gate only what involves a human or the
budget:

* its step-0 notice after each reset (a StepObs with ``local``, no proposal), which starts the
  episode the gate handed out (the gate stays the authority for episode numbers);
* a *takeover request* (a StepObs with the proposal ``a_rl``/``du_rl``/``delta``) when Eq. (23)
  with the minimum hold says a human, or when a station or the fallback drove its previous step.
  The book takes it as the gate's own proposal, and the unchanged :meth:`GateService._act`
  arbitrates (stations, leases, hold times, the fallback) and answers with the ActionCmd;
* every finished step as a labelled Transition on ``sim/<worker>/steps`` (after a restart, first
  the ones its previous process left unacknowledged: ``hiril.sim --spool-dir``) (in one queue with
  its StepObs, so they stay in the order the worker put them). The gate counts the policy's
  steps for the budget rule (the ones it decided are counted when it settles them), ships each
  Transition on as its own (sender = the gate), with the hold / re-send / spool rules of
  hiril.gate.shipper, and resets the worker after a terminal one.

:meth:`LocalInference._publish_tau` sends the threshold's state, the hold of the rate limiter and,
per worker, what was counted and taken (TauState on ``tau``).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

import msgspec
import numpy as np

from hiril.gate.book import Proposal, WorkerBook
from hiril.transport.codec import Reject, Rejected
from hiril.transport.messages import StepObs, TauState, Transition

log = logging.getLogger("hiril.gate")


class LocalInference:
    """Mixin of GateService: local workers' notices, requests and Transitions, and TauState."""

    books: dict[str, WorkerBook]
    _next_tau: float = 0.0
    _tau_hold: str = ""

    def _spec(self) -> dict[str, Any]:
        c = self.cfg
        return {"algo": c.algo, "seed": c.seed, "explore": c.explore, "agent": dataclasses.asdict(c.agent),
                "intervention": dataclasses.asdict(c.intervention)}

    def _new_local(self, w: str, episode: int) -> WorkerBook:
        self._inherited.pop(w, None)
        book = self.books[w] = WorkerBook(w, episode, self.cfg.intervention)
        book.local = True
        return book

    def _ended(self, w: str, episode: int) -> bool:
        """Has this gate, or the one before it (--hold-dir), moved worker ``w`` past ``episode``?
        Not the last episode the gate before it handed out, while this gate has not met the worker:
        that one may still be running, and a local worker met in it keeps it (_adopt)."""
        if episode >= self.next_episode.get(w, 0):
            return False
        return episode != self._inherited.get(w, 0) - 1

    def _handed_before(self, w: str, msg: StepObs) -> bool:
        """Is ``msg`` the step-0 notice (no proposal) of the last episode the gate before this one
        handed worker ``w`` (--hold-dir), while this gate has not met the worker? The worker reset to
        it before that gate went and has taken no step of it: it runs that one, and no number is
        skipped. Not episode 0: a new process of the worker announces episode 0 too, and its previous
        process may have sent steps of episode 0."""
        return msg.step == 0 and not msg.a_rl and 0 < msg.episode == self._inherited.get(w, 0) - 1

    def _adopt(self, book: WorkerBook, episode: int) -> None:
        """A worker met mid-episode (this gate started later): its episode goes on here. The worker
        sends its unacknowledged Transitions again, oldest first, when it sees this gate's token (and
        takes no step while no gate is alive), so they come in order; the learner drops the ones it has."""
        self._reserve(book.worker, episode)
        book.episode, book.state, book.relayed, book.counted, book.delivered = episode, "local", -1, -1, 0
        log.info("worker %s (local inference) joined in episode %d", book.worker, episode)

    def _on_local_obs(self, msg: StepObs, obs: np.ndarray) -> None:
        w = msg.sender
        book = self.books.get(w)
        if msg.view:  # a watched worker's step, for the intention only (_intend reads these fields)
            if book is not None and book.state == "local" and msg.episode == book.episode and msg.a_rl:
                book.obs_msg, book.obs = msg, obs
                book.proposal = Proposal(np.asarray(msg.a_rl, dtype=np.float32), float(msg.du_rl), False,
                                         msg.weight_version)
            return
        if book is None:
            nxt = max(self.next_episode.get(w, 0), msg.episode + (1 if msg.step > 0 else 0))
            ended = self._ended(w, msg.episode) or msg.terminated or msg.truncated  # a notice: "it is over"
            handed = self._handed_before(w, msg)
            book = self._new_local(w, nxt)
            if handed:
                log.info("worker %s joined (local inference, at the start of episode %d)", w, msg.episode)
                self._adopt(book, msg.episode)
                book.take_obs(msg, obs)
                book.state = "local"
                self._publish_tau(force=True)
                return
            if ended or (msg.step == 0 and not msg.a_rl):
                # A worker that starts runs the episode number the gate gives. So does one still in an
                # episode that is over here (this gate sent an EpisodeAbort when it lost the worker: a
                # router outage, a network split): it starts over at its next episode, as a lockstep
                # worker met mid-episode does (GateService._on_obs).
                log.info("worker %s joined (local inference, at episode %d step %d)", w, msg.episode, msg.step)
                self._reset(book, nxt)
                self._publish_tau(force=True)
                return
            # A worker mid-episode (a takeover request, or its notice after its gate's token went and
            # came back): the episode goes on here.
            self._adopt(book, msg.episode)
            if not msg.a_rl:
                self._publish_tau(force=True)
                return
        book.local = True
        if not msg.a_rl and msg.step == 0 and msg.episode != book.episode and book.state != "resetting":
            # A step-0 notice of another episode while the worker runs one: a new process of the worker
            # (it starts at episode 0), e.g. after it handed over its recovered steps. That episode ends
            # as a lost worker's does, and the worker joins again.
            self._worker_gone(w, "started again")
            self._on_local_obs(msg, obs)
            return
        if not msg.a_rl:  # a step-0 notice
            if book.state == "resetting" and msg.episode == book.episode and msg.step == 0:
                book.take_obs(msg, obs)
                book.state = "local"
            elif book.state == "resetting" and time.monotonic() - book.reset_sent > 1.0:
                self._reset(book, book.episode)
            return
        if msg.episode != book.episode:
            return  # a request of an episode this gate has moved the worker on from
        if book.is_repeat_of_inflight(msg):
            f = book.inflight
            assert f is not None
            if time.monotonic() - f.sent > 0.5:  # the decision may have been lost: send it again
                self._send(book, self._cmd(book, f))
            return
        f = book.inflight
        if book.state == "inflight" and f is not None and msg.step == f.step + 1:
            book.early = (msg, obs)  # it overtook the Transition of the step just decided: taken once that is in
            return
        if book.state not in ("local", "resetting"):
            return
        book.take_obs(msg, obs)  # state "decide": _act arbitrates it as it does the gate's own proposals
        book.proposal = Proposal(np.asarray(msg.a_rl, dtype=np.float32), float(msg.du_rl), bool(msg.delta),
                                 msg.weight_version, ahead=msg.ahead)

    def _on_step(self, tr: Transition) -> None:
        w = tr.sender
        if tr.worker != w:
            self.counter.add(Rejected(Reject.SENDER_MISMATCH, f"transition of {tr.worker!r} sent by {w!r}",
                                      self.keys.steps(w), w))
            return
        self._ensure_agent(tuple(tr.obs_shape))
        book = self.books.get(w)
        nxt = self.next_episode.get(w, 0)
        if (book is None and self._ended(w, tr.episode)) or (
                book is not None and tr.episode < min(book.episode, nxt)):
            # Steps of an episode this gate, or the one before it (--hold-dir), has ended or moved the
            # worker on from: a restarted worker's recovered ones (hiril.sim --spool-dir), or those of a
            # worker the gate lost and aborted the episode of (a router outage) that came back. Shipped
            # as they are, in order, ahead of its next episode; the learner keeps the ones it lacks and
            # drops the others.
            self._outbox.append((self.keys.transitions(w), msgspec.structs.replace(tr, sender=self.node.ident)))
            self.counts["recovered"] += 1
            if book is None:  # the worker starts over at its next episode (it waits for TauState to list it)
                log.info("worker %s joined (local inference, in episode %d the gate has ended)", w, tr.episode)
                self._reset(self._new_local(w, nxt), nxt)
                self._publish_tau(force=True)
            return
        if book is None:
            book = self._new_local(w, tr.episode)
            self._adopt(book, tr.episode)
        if tr.episode != book.episode or tr.step <= book.relayed:
            return  # a re-send of what was taken, or of an episode the worker was moved on from
        f = book.inflight
        decided = book.state == "inflight" and f is not None and f.step == tr.step
        if not decided:  # the policy's step: the budget counts it here (the gate's own when it settled them)
            self.gate.observe(np.array([tr.source != "rl"]))
            self.desk.tau = self.gate.tau_risk
            self.counts["local_steps"] += 1
        book.counted = book.relayed = tr.step
        out = msgspec.structs.replace(tr, sender=self.node.ident, t_ns=time.time_ns())
        self.desk.workload.step(w, tr.station if tr.source == "human" else "",
                                bool(tr.info.get("collision")), tr.terminated or tr.truncated,
                                bool(tr.info.get("success")))
        self._outbox.append((self.keys.transitions(w), out))
        book.delivered += 1
        self.counts["transitions"] += 1
        self.counts[tr.source] += 1
        if decided:
            book.inflight, book.state = None, "local"
            early, book.early = book.early, None
            if early is not None and early[0].episode == book.episode and early[0].step == tr.step + 1:
                self._on_local_obs(*early)  # the next takeover request, which came first
        if tr.terminated or tr.truncated:
            self.desk.release(w)
            self.next_episode[w] = book.episode + 1
            if w in self.monitors:
                self.monitors[w].reset()
            self._reset(book, book.episode + 1)

    def _publish_tau(self, force: bool = False) -> None:
        """TauState for the local workers: every --tau-every-ms, and at once when the hold changes."""
        if self.gate is None or not any(b.local for b in self.books.values()):
            return
        now = time.monotonic()
        hold = self._holding_back() or ""
        if not force and hold == self._tau_hold and now < self._next_tau:
            return
        self._next_tau, self._tau_hold = now + self.cfg.tau_every_ms / 1e3, hold
        th = self.gate.threshold
        self.node.publish(self.keys.tau, TauState(
            sender=self.node.ident, tau=float(th.tau), log_tau=float(th.log_tau), steps=int(th.steps),
            hold=hold, workers={b.worker: [b.episode, b.counted, b.relayed] for b in self.books.values() if b.local},
            spec=self._spec(), weight_version=self.weight_version, shard=self.cfg.workers,
            watch=sorted(w for w in self.desk.watched() if w in self.books and self.books[w].local),
            view_hz=self.cfg.intention_hz if self.planner is not None else 0.0, t_ns=time.time_ns()), block=False)
