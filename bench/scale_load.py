"""The load of bench/scale.py: synthetic sim workers and gates on real Zenoh sessions, the observations
they send (recorded once from a real DriveEnv), and this process's view of the run (presence, Metrics,
LearnerProgress, a sink for the gate's transitions)."""

from __future__ import annotations

import heapq
import os
import socket
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from hiril.transport.codec import Decoder, Rejected, encode
from hiril.transport.keys import Keys
from hiril.transport.messages import ActionCmd, LearnerProgress, Metrics, StepObs, Transition
from hiril.transport.session import Node

RUN = "scale"
HUMAN_SHARE = (40, 50)  # steps 40-49 of every 100 are human-labelled in the learner's load (10%)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Canned:
    """Observations, infos and the step-0 scene of a real DriveEnv, recorded once."""

    def __init__(self, scenario: str, n: int, seed: int = 0) -> None:
        from hiril.env import DriveEnv
        from hiril.metrics import step_info

        env = DriveEnv(scenario)
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        self.scene0 = env.scene().to_dict()
        self.scene0["env"] = {"obs": "kinematic", "k_nearest": env.cfg.k_nearest, "obs_gaps": env.cfg.obs_gaps,
                              "obs_slots": env.cfg.obs_slots, "step_length": env.cfg.step_length}
        rows, rewards, infos = [obs], [], []
        episode = 0
        while len(rows) <= n:
            act = np.array([rng.normal(0, 0.05), rng.uniform(-0.2, 0.4)], dtype=np.float32).clip(-1, 1)
            obs, reward, term, trunc, info = env.step(act)
            rows.append(obs)
            rewards.append(float(reward))
            infos.append(step_info(info))
            if term or trunc:
                episode += 1
                obs, _ = env.reset(seed=seed + episode)
                rows.append(obs)
                rewards.append(0.0)
                infos.append({})
        env.close()
        self.obs = np.asarray(rows[:n + 1], dtype="<f4")
        self.rewards, self.infos = rewards[:n], [{**i, "success": False} if i else i for i in infos[:n]]
        self.obs_bytes = [o.tobytes() for o in self.obs]
        self.shape = [int(d) for d in self.obs.shape[1:]]

    def __len__(self) -> int:
        return len(self.rewards)


class Inbox:
    """One queue for the samples of many subscriptions: a callback only appends (tag, payload, time)."""

    def __init__(self, capacity: int = 1 << 16) -> None:
        self.q: deque[tuple[int, bytes, float]] = deque(maxlen=capacity)
        self.cond = threading.Condition()

    def callback(self, tag: int) -> Any:
        def cb(sample: Any) -> None:
            item = (tag, sample.payload.to_bytes(), time.perf_counter())
            with self.cond:
                self.q.append(item)
                self.cond.notify()
        return cb

    def take(self, timeout: float) -> list[tuple[int, bytes, float]]:
        with self.cond:
            if not self.q and timeout > 0:
                self.cond.wait(timeout)
            items = list(self.q)
            self.q.clear()
        return items


class Observer:
    """This process's view of the run: gate presence, the services' Metrics, the learner's progress,
    and (sink) a count of the gate's transitions."""

    def __init__(self, endpoint: str, mode: str) -> None:
        self.node = Node.connect(endpoint, Keys(RUN), "station", "scale-observer", timeout_s=30, mode=mode)
        self.gates: set[str] = set()
        self.learners: set[str] = set()
        self.metrics: dict[str, list[tuple[float, dict[str, float]]]] = {}
        self.progress: LearnerProgress | None = None
        self.transitions = 0
        self._alive = self.node.watch_alive(None, capacity=4096)
        self._mq = self.node.subscribe(self.node.keys.metrics_all, capacity=8192)
        self._pq = self.node.subscribe(self.node.keys.learner_progress, capacity=4096)
        self._mdec, self._pdec = Decoder(Metrics), Decoder(LearnerProgress)
        self._sink: Any = None

    def sink_transitions(self) -> None:
        def count(_sample: Any) -> None:
            self.transitions += 1  # a CPython int += in one callback thread
        self._sink = self.node.session.declare_subscriber(self.node.keys.transitions_all, count)

    def pump(self) -> None:
        for it in self._alive.drain():
            role, ident = self.node.keys.parse_alive(it.key)
            group = self.gates if role == "gate" else self.learners if role == "learner" else None
            if group is not None:
                (group.add if it.kind == "put" else group.discard)(ident)
        for it in self._mq.drain():
            m = self._mdec.decode(it.payload)
            if not isinstance(m, Rejected):
                self.metrics.setdefault(m.sender, []).append((m.t_ns / 1e9, dict(m.values)))
        for it in self._pq.drain():
            p = self._pdec.decode(it.payload)
            if not isinstance(p, Rejected):
                self.progress = p

    def latest(self, sender: str) -> tuple[float, dict[str, float]]:
        self.pump()
        ms = self.metrics.get(sender)
        return ms[-1] if ms else (0.0, {})

    def fresh(self, sender: str, work: Any = None, timeout_s: float = 60.0) -> tuple[float, dict[str, float]]:
        """The first Metrics of ``sender`` published from now on (bounded); ``work(seconds)`` keeps the
        load going meanwhile (else it sleeps)."""
        t0, deadline = time.time(), time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            t, v = self.latest(sender)
            if t >= t0:
                return t, v
            (work or time.sleep)(0.01)
        raise RuntimeError(f"no Metrics from {sender} within {timeout_s} s")

    def close(self) -> None:
        if self._sink is not None:
            self._sink.undeclare()
        self.node.close()


def cpu_s(pid: int) -> float:
    """User + system CPU seconds process ``pid`` has used (/proc): what it cost, whatever else ran."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentiles(xs: list[float]) -> tuple[float, float]:
    if not xs:
        return float("nan"), float("nan")
    a = np.asarray(xs)
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


# -- the gate's load: synthetic sim workers ---------------------------------------------------


class Workers:
    """``n`` synthetic sim workers on their own sessions, driven by one loop in this process."""

    def __init__(self, endpoint: str, mode: str, ids: list[str], canned: Canned, rate: float,
                 episode_steps: int, known_gates: set[str]) -> None:
        self.ids, self.canned, self.rate, self.episode_steps = ids, canned, rate, episode_steps
        self.inbox = Inbox()
        self.nodes: list[Node] = []
        self.subs: list[Any] = []
        for i, wid in enumerate(ids):
            node = Node.connect(endpoint, Keys(RUN), "sim", wid, timeout_s=30, mode=mode)
            self.nodes.append(node)
            self.subs.append(node.session.declare_subscriber(node.keys.cmd(wid), self.inbox.callback(i)))
            node.announce()
        n = len(ids)
        self.dec = Decoder(ActionCmd, is_known_sender=known_gates.__contains__)
        self.episode, self.step = [0] * n, [0] * n
        self.sent_at = [0.0] * n  # perf_counter() of the StepObs awaiting its command
        self.republished = [False] * n
        self.last: list[StepObs | None] = [None] * n
        self.step_t = [0.0] * n  # when the worker's last step began (pacing)
        self.decisions: list[tuple[float, int, float]] = []  # (receipt, worker, latency ms) of answered steps
        self.resets = 0
        self._due: list[tuple[float, int, int]] = []  # (publish at, worker, seq answered) heap

    def _publish(self, i: int, seq: int) -> None:
        k, c = self.step[i], self.canned
        j = (self.episode[i] * 7919 + i * 104729 + k) % len(c)  # workers and episodes see different rows
        end = k >= self.episode_steps
        msg = StepObs(sender=self.ids[i], episode=self.episode[i], step=k, obs=c.obs_bytes[j], obs_shape=c.shape,
                      reward=c.rewards[j] if k else 0.0, truncated=end, scene=c.scene0 if k == 0 else {},
                      info=c.infos[j] if k else {}, action_seq=seq, t_ns=time.time_ns())
        self.last[i], self.republished[i] = msg, False
        self.sent_at[i] = self.step_t[i] = time.perf_counter()
        self.nodes[i].publish(self.nodes[i].keys.obs(self.ids[i]), msg)

    def start(self) -> None:
        for i in range(len(self.ids)):
            self._publish(i, -1)

    def _on_cmd(self, i: int, payload: bytes, t: float) -> None:
        cmd = self.dec.decode(payload)
        if isinstance(cmd, Rejected) or cmd.update:
            return
        if cmd.reset:
            self.episode[i], self.step[i] = cmd.episode, 0
            self.resets += 1
            self._publish(i, -1)
            return
        if cmd.episode != self.episode[i] or cmd.step != self.step[i] or self.step[i] >= self.episode_steps:
            return  # a repeat, or a command for a step already taken
        if not self.republished[i]:
            self.decisions.append((t, i, (t - self.sent_at[i]) * 1e3))
        self.step[i] += 1
        due = self.step_t[i] + 1.0 / self.rate if self.rate > 0 else 0.0
        if due <= time.perf_counter():
            self._publish(i, cmd.seq)
        else:
            heapq.heappush(self._due, (due, i, cmd.seq))

    def run_until(self, t_end: float) -> None:
        """Answer commands and publish due StepObs until perf_counter() reaches ``t_end``."""
        next_check = 0.0
        while (now := time.perf_counter()) < t_end:
            wait = min(t_end - now, 0.005, (self._due[0][0] - now) if self._due else 0.005)
            for i, payload, t in self.inbox.take(max(0.0, wait)):
                self._on_cmd(i, payload, t)
            now = time.perf_counter()
            while self._due and self._due[0][0] <= now:
                _, i, seq = heapq.heappop(self._due)
                self._publish(i, seq)
            if now >= next_check:  # re-publish what stays unanswered, as hiril.sim does
                next_check = now + 0.05
                for i, msg in enumerate(self.last):
                    if msg is not None and now - self.sent_at[i] > 0.5 and not any(d[1] == i for d in self._due):
                        self.nodes[i].publish(self.nodes[i].keys.obs(self.ids[i]), msg)
                        self.sent_at[i], self.republished[i] = now, True

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        for node in self.nodes:
            node.close()


# -- the learner's load: synthetic gates ------------------------------------------------------


class Gates:
    """``n`` synthetic gates on their own sessions, each shipping for ``per_gate`` workers."""

    def __init__(self, endpoint: str, mode: str, prefix: str, n: int, per_gate: int, canned: Canned,
                 episode_steps: int, seed: int) -> None:
        self.canned, self.episode_steps = canned, episode_steps
        self.nodes = [Node.connect(endpoint, Keys(RUN), "gate", f"{prefix}g{j}", timeout_s=30, mode=mode)
                      for j in range(n)]
        for node in self.nodes:
            node.announce()
        self.workers = [[f"{prefix}g{j}-w{i}" for i in range(per_gate)] for j in range(n)]
        self.pos = {w: [0, 0] for ws in self.workers for w in ws}  # worker -> [episode, step]
        self.rng = np.random.default_rng(seed)
        self.sent = 0

    def _transition(self, sender: str, worker: str, salt: int) -> Transition:
        episode, k = self.pos[worker]
        c = self.canned
        j = (episode * 7919 + salt * 104729 + k) % len(c)
        a_rl = [float(x) for x in self.rng.uniform(-1, 1, 2)]
        human = HUMAN_SHARE[0] <= k % 100 < HUMAN_SHARE[1]
        a_h = [float(x) for x in self.rng.uniform(-1, 1, 2)] if human else None
        last = k == self.episode_steps - 1
        self.pos[worker] = [episode + 1, 0] if last else [episode, k + 1]
        return Transition(
            sender=sender, worker=worker, episode=episode, step=k, obs=c.obs_bytes[j], next_obs=c.obs_bytes[j + 1],
            obs_shape=c.shape, action=a_h or a_rl, action_rl=a_rl, action_h=a_h, reward=c.rewards[j],
            reward_shaped=c.rewards[j], terminated=False, truncated=last, du_rl=float(self.rng.exponential(0.01)),
            du_h=float(self.rng.exponential(0.01)) if human else None, delta=int(human),
            source="human" if human else "rl", station="op-0" if human else "", info=c.infos[j], t_ns=time.time_ns())

    def ship(self, j: int) -> int:
        """One pass of gate ``j``: a transition of each of its workers, in order (TransitionShipper.deliver)."""
        node = self.nodes[j]
        for i, w in enumerate(self.workers[j]):
            node.publish(node.keys.transitions(w), encode(self._transition(node.ident, w, j * 1000 + i)))
        self.sent += len(self.workers[j])
        return len(self.workers[j])

    def close(self) -> None:
        for node in self.nodes:
            node.close()
