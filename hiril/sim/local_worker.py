"""The loop of a worker that infers locally (``hiril.sim --inference local``; hiril.sim.local).

Phases: ``join`` (its step-0 notice is out; it waits for the gate's reset, which hands it the
episode number, and for the gate's TauState, which gives the agent), ``run`` (steps: each one
proposes locally; the policy's steps go on at once, the others are takeover requests that wait
for the gate's ActionCmd), ``reset`` (the episode ended; its Transitions are out; it waits for
the gate's reset as in the lockstep design). While waiting it serves scene gets and sends its
unacknowledged Transitions again every ``republish_s``. A worker started with a spool that holds
Transitions of its previous process first hands them to a gate (:meth:`LocalWorker._recover`).
"""

from __future__ import annotations

import logging
import time
from collections import deque
from typing import Any

import numpy as np

from hiril.env.training_view import episode_seed
from hiril.gate.book import Proposal
from hiril.sim.local import MAX_UNACKED, LocalPolicy, Window, decode_cmd, make_transition
from hiril.sim.worker import SimConfig, SimWorker
from hiril.transport.messages import ActionCmd
from hiril.transport.session import Node

log = logging.getLogger("hiril.sim")

RECOVER_SENDS = 3
"""How many republish periods a restarted worker gives a gate to acknowledge its recovered steps."""


class LocalWorker(SimWorker):
    """A SimWorker that runs the gate's decision itself and asks the gate only about humans."""

    def __init__(self, cfg: SimConfig, node: Node, env: Any) -> None:
        super().__init__(cfg, node, env)
        self.policy = LocalPolicy(node, self.worker, cfg.seed, tuple(env.observation_space.shape), self.gates)
        self.window = Window(node, node.keys.steps(self.worker), cfg.republish_s, cfg.spool_path(self.worker),
                             self.worker, cfg.batch_steps, cfg.batch_ms / 1e3)
        self.phase = "join"
        self.cur: np.ndarray | None = None  # s_t in the training view (what the gate and learner get)
        self.engaged = False  # a station or the fallback drove the previous step: the next one asks the gate
        self.want_scene = False  # the gate's last command asked for the scene of the next step
        self.pending: ActionCmd | None = None  # a reset that came before the agent could be built
        self.req_ms: deque[float] = deque(maxlen=2000)  # takeover request -> the gate's decision
        self.counts = {"local_steps": 0, "requests": 0, "views": 0, "lookahead": 0}
        self._prev: tuple[float, dict[str, Any]] = (0.0, {})  # reward and info that led to s_t
        self._view_at = -1e9  # time.monotonic() of the last view sent (a watched worker, _view)
        # A gate vanished (a router outage, a restart): the gate may have lost this worker and ended its
        # episode. No step until a TauState lists the worker in its own episode again (_gates_and_acks).
        self.unlisted = False

    # -- episodes ------------------------------------------------------------------------
    def reset(self, episode: int) -> None:
        self.episode, self.step, self.done, self.ep_reward = episode, 0, False, 0.0
        seed = episode_seed(self.cfg.seed, episode)
        obs, info = self.env.reset(seed=seed)
        if self.ledger is not None:
            self.ledger.reset(episode)
        self.view.reset(seed)
        self.last_step_t = time.monotonic()
        self.cur = self.view(obs)
        self._prev = (0.0, info)
        self.policy.takeovers.reset()
        if self.policy.monitor is not None:
            self.policy.monitor.reset()
        self.engaged = self.want_scene = False
        self._publish(self.cur, 0.0, False, False, info, -1)  # the step-0 notice (with the road)

    def _on_reset(self, cmd: ActionCmd) -> bool:
        """Obey the gate's reset; False when --max-episodes is reached (the worker exits)."""
        if self.phase == "run" and cmd.episode == self.episode:
            return True  # a repeat of the reset that started this episode
        if not self.policy.ready:
            self.pending = cmd  # the agent comes with the gate's first TauState
            return True
        self.pending = None
        if self.cfg.max_episodes is not None and self.episodes_done >= self.cfg.max_episodes:
            return False
        # A reset comes after the gate took the episode's terminal Transition (or found nothing to take):
        # it acknowledges everything before it.
        self.window.drop_before(cmd.episode)
        self.reset(cmd.episode)
        self.phase = "run"
        return True

    # -- bus ------------------------------------------------------------------------------
    def _bus(self) -> None:
        self.window.flush_due()
        self._gates_and_acks()
        self._serve_scene()
        if self.metrics.due():
            self.metrics.publish(self._values(), self.steps_total)

    def _gates_and_acks(self) -> None:
        for item in self.presence.drain():
            gid = item.key.rsplit("/", 1)[-1]
            (self.gates.add if item.kind == "put" else self.gates.discard)(gid)
            if item.kind == "put":  # a gate that starts takes the worker's episode on from its oldest
                self.window.resend_due(now=True)  # unacknowledged step: that comes first
            else:
                self.unlisted = True
        if self.policy.poll():
            self.window.ack(self.policy.relayed())
            if self.unlisted and self.policy.listed_in() == self.episode:
                self.unlisted = False

    def _can_step(self) -> bool:
        hold = self.policy.hold
        return (self.phase == "run" and self.policy.ready and bool(self.gates) and not self.unlisted
                and len(self.window) < MAX_UNACKED
                and (hold == "" or (hold == "utd" and self.engaged)))  # the rate limit holds the policy's steps

    def _recover(self, stop: Any) -> None:
        """Before the first episode: hand a gate the Transitions this worker's previous process left
        unacknowledged in its spool (--spool-dir), oldest first, and wait until the gate has taken
        them. A gate that met the worker mid-episode (it died with the worker) takes the episode on
        and acknowledges them; one that had already ended the episode relays them (the learner keeps
        those it lacks) and resets the worker, whose TauState entry then lies past them. A gate that
        says nothing: after RECOVER_SENDS sends the worker goes on."""
        n, (episode, first), last = len(self.window), self.window.items[0][:2], self.window.items[-1][1]
        log.warning("%d steps (episode %d, steps %d-%d) that this worker's previous process took were not "
                    "acknowledged by a gate: sending them first (from %s)", n, episode, first, last,
                    self.window.spool_path)
        deadline = None
        while not stop.is_set() and len(self.window):
            self._gates_and_acks()
            if self.gates and deadline is None:
                deadline = time.monotonic() + RECOVER_SENDS * self.cfg.republish_s
                self.window.resend_due(now=True)
            elif deadline is not None and time.monotonic() > deadline:
                break
            self.window.resend_due()
            time.sleep(0.002)
        left = self.window.clear()
        log.info("recovered steps: %d acknowledged by the gate, %d relayed without acknowledgement", n - left, left)

    def run(self, stop: Any) -> int:
        if len(self.window):
            self._recover(stop)
        self.reset(0)  # an observation to announce; the gate answers with the episode to run
        while not stop.is_set():
            self._bus()
            if self.pending is not None and self.policy.ready and not self._on_reset(self.pending):
                break
            while self._stash:  # commands met while a paced step was held (a reset of a restarted gate)
                cmd = self._stash.popleft()
                if cmd.reset and not self._on_reset(cmd):
                    return self._close()
            if self._can_step():
                if len(self.cmds):  # a reset of a gate that restarted, or a stale command
                    cmd = decode_cmd(self.dec, self.cmds.get(timeout=0))
                    if cmd is not None and cmd.reset and not self._on_reset(cmd):
                        break
                    continue
                self._step(stop)
                continue
            item = self.cmds.get(timeout=0.001)
            if item is not None:
                cmd = decode_cmd(self.dec, item)
                if cmd is not None and cmd.reset and not self._on_reset(cmd):
                    break
            elif self.phase == "join" and time.monotonic() - self.last_pub > self.cfg.republish_s:
                self._send()
            elif (self.unlisted and self.phase in ("run", "reset") and self.gates
                  and time.monotonic() - self.last_pub > self.cfg.republish_s):
                self._announce()
            self.window.resend_due()
        return self._close()

    def _announce(self) -> None:
        """Tell a gate that does not list this worker where it is: a notice of the current step (no
        proposal; ``terminated`` when the episode is over and the worker waits for its reset). A
        gate that has lost the worker takes the episode on or resets it to its next one
        (hiril.gate.local); one that still has it takes no notice."""
        reward, info = self._prev
        self._publish(self.cur, reward, self.done, False, info, -1)

    def _close(self) -> int:
        self.window.flush()
        self.metrics.publish(self._values(), self.steps_total)
        self.policy.close()
        self.window.close()
        if self.ledger is not None:
            self.ledger.close()
        return 0

    # -- one step -------------------------------------------------------------------------
    def _request(self, stop: Any, p: Proposal) -> ActionCmd | None:
        """Publish the takeover request (this step's StepObs with the proposal ``p``) and wait for the
        gate's decision; None when a reset or stop came first."""
        self.counts["requests"] += 1
        self.window.flush()  # the steps before it go first: the gate counts them before it decides
        reward, info = self._prev
        self._publish(self.cur, reward, False, False, info, -1, self.want_scene,
                      proposal={"a_rl": [float(x) for x in p.a_rl], "du_rl": max(p.du_rl, 0.0), "delta": p.delta,
                                "weight_version": p.weight_version, "ahead": p.ahead})
        t0, episode, step = time.perf_counter(), self.episode, self.step
        while not stop.is_set():
            self._bus()
            item = self.cmds.get(timeout=0.001)
            if item is None:
                if time.monotonic() - self.last_pub > self.cfg.republish_s:
                    self._send()
                self.window.resend_due()
                continue
            cmd = decode_cmd(self.dec, item)
            if cmd is None or cmd.update:
                continue
            if cmd.reset:
                self.pending = cmd if cmd.episode != self.episode else None
                if self.pending is not None:
                    self.phase = "reset"
                    return None
                continue
            if cmd.episode == episode and cmd.step == step:
                if not self._republished:
                    self.req_ms.append((time.perf_counter() - t0) * 1e3)
                return cmd
        return None

    def _view(self, a_rl: np.ndarray, du: float, version: int) -> None:
        """A station watches this worker: now and then send the gate this step with its proposal and
        scene, without waiting, so that it can draw the policy's intention (hiril.gate.intention)."""
        st = self.policy.state
        if st is None or self.worker not in st.watch or not st.view_hz > 0:
            return
        now = time.monotonic()
        if now - self._view_at < 1.0 / st.view_hz:
            return
        self._view_at = now
        self.counts["views"] += 1
        reward, info = self._prev
        self._publish(self.cur, reward, False, False, info, -1, True,
                      proposal={"a_rl": [float(x) for x in a_rl], "du_rl": max(du, 0.0), "weight_version": version,
                                "view": True})

    def _step(self, stop: Any) -> None:
        assert self.cur is not None
        ep, t, s = self.episode, self.step, self.cur
        p = self.policy.propose(s, self.env.scene, self.policy.lookahead_model(ep, self._road, self._layout))
        a_rl, du, version = p.a_rl, p.du_rl, p.weight_version
        self.counts["lookahead"] += int(p.ahead)  # a step given to a station by the look-ahead alone
        changes: list[tuple[float, list[float]]] = []
        if p.delta or self.engaged:  # a human may drive: the gate decides (stations, leases, fallback)
            cmd = self._request(stop, p)
            if cmd is None:
                return
            source, station = cmd.source, cmd.station
            a_h = [float(x) for x in cmd.action] if source != "rl" else None
            if cmd.paced:  # a person drives: wall-clock pace, their fresher inputs from arrival (late binding)
                changes = self._hold(cmd)
            self.engaged, self.want_scene = source != "rl", cmd.scene
        else:
            source, station, a_h = "rl", "", None
            self.want_scene = False
            self.counts["local_steps"] += 1
            self._view(a_rl, du, version)
        st = self.policy.settle(ep, t, s, a_rl, du, source, a_h)  # Eq. (22), DU(s, a_H), labels, the budget
        obs, reward, terminated, truncated, info = self._env_step(st.action, changes)
        nxt = self.view(obs)
        rec = self.policy.takeovers.record(bool(st.delta), float(reward))  # Eq. (25) onset shaping
        self.window.send(make_transition(self.worker, ep, t, s, nxt, st, float(reward), rec.reward_shaped,
                                         bool(terminated), bool(truncated), info, station, version,
                                         p.ahead if self.policy.gate.lookahead is not None else None),
                         flush=self.done)  # an episode's last step: the gate resets the worker on it
        self.cur, self._prev = nxt, (float(reward), info)
        if self.done:
            self.episodes_done += 1
            self.phase = "reset"
            log.info("episode %d ended after %d steps: reward %.2f, distance %.1f m%s", ep, self.step,
                     self.ep_reward, info.get("distance_travelled", 0.0),
                     " (collision)" if info.get("collision") else "")
            self.metrics.publish(self._values(info), self.steps_total)

    def _values(self, info: dict[str, Any] | None = None) -> dict[str, float]:
        v = super()._values(info)
        v.update({f"sim/{k}": float(n) for k, n in self.counts.items()})
        v.update({"sim/unacked": float(len(self.window)), "sim/resent": float(self.window.resent),
                  "sim/step_messages": float(self.window.messages),
                  "weights/version": float(self.policy.weight_version)})
        if self.policy.gate is not None:
            v["sim/tau"] = float(self.policy.gate.tau_risk)
        for name, xs in (("infer", self.policy.infer_ms), ("request_rtt", self.req_ms)):
            if xs:
                arr = np.asarray(xs)
                v[f"sim/{name}_ms_p50"], v[f"sim/{name}_ms_p99"] = np.percentile(arr, 50), np.percentile(arr, 99)
        return v
