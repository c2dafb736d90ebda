"""``python -m hiril.sim``: one simulator worker (libsumo DriveEnv) on the Zenoh bus.

    python -m hiril.sim --zenoh tcp/HOST:7447 --run default --worker-id sim-0 --scenario 0 --seed 0

Lockstep with the gate: publish ``StepObs`` on ``sim/<worker>/obs`` after every reset and
step, wait for the ``ActionCmd`` on ``sim/<worker>/cmd`` that answers it, apply it, repeat.
Steps as fast as the gate answers, or at wall-clock pace (one ``step_length`` per step)
while the command says ``paced`` (a person drives): then the worker holds the step for its
0.1 s and applies the person's fresher inputs (ActionCmd ``update``) from the moment they
arrive (late binding, DriveEnv.step(changes=...)). Episode ``e`` is reset with seed
``seed * 100_003 + e``, as in the embedded trainer.

Building the scene costs as much as a SUMO step, so (like the embedded trainer, which
builds it only when an operator looks) ``StepObs.scene`` is filled on step 0 (with the
road, static within an episode), when the command asked for it (``ActionCmd.scene``: the
gate sets it while a takeover is pending or held) and every ``scene_every`` steps;
otherwise it is empty. The queryable ``sim/<worker>/scene`` answers a get with the
current full scene (MessagePack map with road, ``episode``, ``step`` and the ``env`` layout), e.g. for a
station granted a worker whose last StepObs had no scene, or a console watching.
While a StepObs stays unanswered the worker re-publishes it
every ``republish_s`` (a gate that starts later, or restarts, picks the worker up).
"""

from __future__ import annotations

import logging
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
import numpy as np
import tyro

from hiril.env.drive_env import EnvConfig
from hiril.env.observation import check_slots
from hiril.env.training_view import TrainingView, ViewConfig, episode_seed
from hiril.metrics import step_info
from hiril.sim.ledger import StepLedger
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import check_id
from hiril.transport.messages import MAX_BATCH_STEPS, ActionCmd, StepObs, obs_to_bytes
from hiril.transport.service import (
    MetricsTicker,
    ServiceConfig,
    announce_ready,
    check_spin_us,
    connect,
    default_id,
    parse_cli,
    setup_logging,
    stop_on_signals,
)
from hiril.transport.session import Node

log = logging.getLogger("hiril.sim")



@dataclass(frozen=True)
class SimConfig(ServiceConfig):
    """One simulator worker."""

    worker_id: str = ""
    """Worker id (key chunk); default sim-<hostname>-<pid>, unique per process (compose --scale)."""
    scenario: str = "0"
    """Scenario: 0-5, s0-s5, or a path to a scenario spec."""
    seed: int = 0
    """Seeds the resets: episode e uses seed * 100_003 + e."""
    obs: str = "kinematic"
    """Observation: kinematic or bev (the gate and learner take the shape from the messages)."""
    obs_gaps: bool = EnvConfig.obs_gaps
    """Kinematic obs: vehicles as bumper-to-bumper gaps (hiril.env.EnvConfig.obs_gaps); every
    worker of a run must agree."""
    obs_slots: str = EnvConfig.obs_slots
    """Kinematic obs: "lanes" or "nearest" vehicle blocks (hiril.env.EnvConfig.obs_slots); every
    worker of a run must agree."""
    view: Annotated[ViewConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ViewConfig)
    """The training view the gate and learner get (as hiril.train's; the stations drive on the full
    scene); every worker of a run should agree."""
    time_limit_s: float | None = None
    """Override the scenario's episode time limit (s)."""
    scene_every: int = 0
    """Also fill StepObs.scene every this many steps (0: only step 0 and when the gate asks)."""
    republish_s: float = 0.5
    """Re-publish an unanswered StepObs this often (s)."""
    max_episodes: int | None = None
    """Exit 0 after this many finished episodes (benchmarks); None = run until SIGTERM."""
    spin_us: float = 0.0
    """Poll instead of sleeping for up to this many microseconds after publishing a StepObs, while
    its ActionCmd is due: the step goes on sooner (see hiril.gate --spin-us) at the price of a busy
    core while waiting. 0 = sleep (default)."""
    inference: Literal["gate", "local"] = "local"
    """Where a_RL and DU are computed. "gate": the gate, batched over all workers, every step a
    round trip (StepObs -> ActionCmd); right where many workers share one accelerator. "local": this
    worker, with the gate's agent and the learner's weights (NumPy mirror); only steps that may need
    a human wait for the gate (hiril.sim.local, docs/distributed.md). The gate serves both kinds.
    Default local: on the 2-core reference machine it stepped 1.75x as fast as gate mode with the
    same decisions (bench/transport.py); give it --spool-dir (hiril.up and compose do) so that a
    worker killed together with its gate loses no more than a lockstep one."""
    batch_steps: int = 32
    """Local inference: send the policy's steps to the gate in batches of up to this many Transitions
    (hiril.transport.messages.StepBatch), so that neither this worker nor the gate pays a message
    per step; a batch also goes out after --batch-ms, before a takeover request and after an
    episode's last step. 1 = a message per step."""
    batch_ms: float = 10.0
    """Local inference: the longest a finished step waits for its batch (ms). The gate counts the
    policy's steps for the budget when they arrive, so this adds to the lag of its threshold,
    which the worker makes up for by re-applying its own uncounted steps (hiril.sim.local)."""
    spool_dir: Path | None = None
    """Local inference: keep the Transitions the gate has not acknowledged yet on disk too, in
    <spool-dir>/unacked-<run>-<worker>.log, so that a worker killed with its gate (a host reboot)
    loses none of them: its next process, with the same --worker-id, sends them before its first
    step (hiril.sim.local.Window). hiril.up and compose put it beside the gate's --hold-dir. Gate
    inference keeps nothing there (a lockstep worker has at most the step in flight). None = memory only."""
    ledger: Path | None = None
    """Append every env step taken (worker, episode, step) and how each episode ended to this file
    (hiril.sim.ledger: JSON lines, one write per record), for the "nothing lost" check
    python -m hiril.experiments.ledger; a restarted worker appends. None = no ledger."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.worker_id:
            check_id(self.worker_id, "--worker-id")
        if self.obs not in ("kinematic", "bev"):
            raise ValueError(f"--obs must be kinematic or bev, got {self.obs!r}")
        check_slots(self.obs_slots, "--obs-slots")
        if self.scene_every < 0:
            raise ValueError(f"--scene-every must be >= 0 (0 = on demand only), got {self.scene_every}")
        if self.republish_s <= 0:
            raise ValueError(f"--republish-s must be > 0, got {self.republish_s}")
        check_spin_us(self.spin_us)
        if self.inference not in ("gate", "local"):
            raise ValueError(f"--inference must be gate or local, got {self.inference!r}")
        if self.max_episodes is not None and self.max_episodes < 1:
            raise ValueError(f"--max-episodes must be >= 1 or omitted, got {self.max_episodes}")
        if not 1 <= self.batch_steps <= MAX_BATCH_STEPS:
            raise ValueError(f"--batch-steps must be 1-{MAX_BATCH_STEPS}, got {self.batch_steps}")
        if not 0 <= self.batch_ms <= 1000:
            raise ValueError(f"--batch-ms must be 0-1000 (ms), got {self.batch_ms}")
        if self.spool_dir is not None and self.spool_dir.exists() and not self.spool_dir.is_dir():
            raise ValueError(f"--spool-dir {self.spool_dir} is a file: give a directory (it is created if missing)")

    def spool_path(self, worker: str) -> Path | None:
        """Where worker ``worker`` keeps its unacknowledged Transitions (``--spool-dir``), or None."""
        return self.spool_dir / f"unacked-{self.run}-{worker}.log" if self.spool_dir is not None else None


class SimWorker:
    """The worker's loop state around one DriveEnv (call :meth:`run`)."""

    def __init__(self, cfg: SimConfig, node: Node, env: Any) -> None:
        self.cfg, self.node, self.env = cfg, node, env
        self.worker = node.ident
        keys = node.keys
        self.cmds = node.subscribe(keys.cmd(self.worker), capacity=64)
        self.scene_q = node.serve(keys.scene(self.worker))
        self.gates: set[str] = set()
        self.presence = node.watch_alive("gate")
        self.dec = Decoder(ActionCmd, is_known_sender=self.gates.__contains__)
        self.metrics = MetricsTicker(node, cfg.metrics_every_s, cfg.router_lost_warn_s)
        self.episode, self.step, self.done = -1, 0, False
        self.last_obs: StepObs | None = None
        self.last_pub = 0.0
        self._sent_ns, self._republished = 0, False
        self.last_step_t = 0.0
        self.ep_reward, self.episodes_done, self.steps_total = 0.0, 0, 0
        self.rtt_ms: deque[float] = deque(maxlen=2000)  # step round trips (rl steps), latest window
        self._stash: deque[ActionCmd] = deque()  # commands met while holding a paced step
        self.inputs_late = 0  # ActionCmd updates applied within a paced step
        self._road: dict[str, Any] = {}
        self._layout = env.layout()
        space = env.observation_space
        self.view = TrainingView(cfg.view.sensor_range, cfg.view.obs_noise, cfg.seed, space.low, space.high,
                                 kinematic=cfg.obs == "kinematic")
        self.ledger = StepLedger(cfg.ledger, self.worker) if cfg.ledger is not None else None

    # -- env side -------------------------------------------------------------------
    def _publish(self, obs: np.ndarray, reward: float, terminated: bool, truncated: bool,
                 info: dict[str, Any], seq: int, want_scene: bool = False,
                 applied: list[float] | None = None, proposal: dict[str, Any] | None = None) -> None:
        every = self.cfg.scene_every
        light: dict[str, Any] = {}
        if self.step == 0:
            light = self.env.scene().to_dict()
            self._road = light["road"]
            light["env"] = self._layout  # what the gate needs to roll the policy forward (hiril.gate.intention)
        elif want_scene or (every > 0 and self.step % every == 0):
            light = {k: v for k, v in self.env.scene().to_dict().items() if k != "road"}
        data, shape = obs_to_bytes(obs)
        self.last_obs = StepObs(sender=self.worker, episode=self.episode, step=self.step, obs=data, obs_shape=shape,
                                reward=float(reward), terminated=bool(terminated), truncated=bool(truncated),
                                scene=light, info=step_info(info), action_seq=seq,
                                applied=[float(x) for x in applied] if applied else [],
                                local=self.cfg.inference == "local", **(proposal or {}), t_ns=time.time_ns())
        self._send()

    def _send(self) -> None:
        assert self.last_obs is not None
        self._republished = self.last_pub > 0 and self.last_obs.t_ns == self._sent_ns
        self._sent_ns = self.last_obs.t_ns
        self.last_pub = time.monotonic()
        self.node.publish(self.node.keys.obs(self.worker), self.last_obs)

    def reset(self, episode: int) -> None:
        self.episode, self.step, self.done, self.ep_reward = episode, 0, False, 0.0
        seed = episode_seed(self.cfg.seed, episode)
        obs, info = self.env.reset(seed=seed)
        if self.ledger is not None:
            self.ledger.reset(episode)
        self.view.reset(seed)  # per episode: a restarted worker sees an episode as it did before
        self.last_step_t = time.monotonic()
        self._publish(self.view(obs), 0.0, False, False, info, -1)

    def _hold(self, cmd: ActionCmd) -> list[tuple[float, list[float]]]:
        """Paced step: wait out this step's wall-clock interval, taking the person's fresher
        inputs (ActionCmd updates) as they arrive; returns them as (fraction of the step,
        action) for DriveEnv.step(changes=...): each drives the ego from its arrival on."""
        dt = self.env.cfg.step_length
        start = self.last_step_t
        changes: list[tuple[float, list[float]]] = []
        while (now := time.monotonic()) < start + dt:
            self._serve_scene()
            item = self.cmds.get(timeout=min(start + dt - now, 0.005))
            if item is None:
                continue
            upd = self.dec.decode(item.payload, key=item.key)
            if isinstance(upd, Rejected):
                continue
            if not upd.update:
                self._stash.append(upd)  # e.g. a reset from a restarted gate: handled after this step
                continue
            if (upd.episode, upd.step, upd.seq, upd.station, upd.epoch) != (cmd.episode, cmd.step, cmd.seq,
                                                                            cmd.station, cmd.epoch):
                continue  # late update of an earlier step, or of another lease: stale
            frac = (time.monotonic() - start) / dt
            if changes and frac <= changes[-1][0]:
                changes[-1] = (changes[-1][0], list(upd.action))  # same instant: the newer input wins
            elif 0.0 < frac < 1.0:
                changes.append((frac, list(upd.action)))
                self.inputs_late += 1
        return changes

    def _env_step(self, action: Any, changes: list[tuple[float, list[float]]]) -> tuple:
        """Step the env with ``action`` (and the in-step input ``changes``) and count it; the ledger
        gets the step before anything about it goes out, so it has every step the gate may see.
        Returns the env's (obs, reward, terminated, truncated, info)."""
        ep, t = self.episode, self.step
        obs, reward, terminated, truncated, info = self.env.step(np.asarray(action, dtype=np.float32), changes)
        self.last_step_t = time.monotonic()
        self.step += 1
        self.steps_total += 1
        self.ep_reward += float(reward)
        self.done = bool(terminated or truncated)
        if self.ledger is not None:
            self.ledger.step(ep, t, bool(terminated), bool(truncated))
        return obs, reward, terminated, truncated, info

    def apply(self, cmd: ActionCmd) -> None:
        changes: list[tuple[float, list[float]]] = []
        if cmd.paced:  # a person drives: one step per step_length of wall-clock time
            # The command carries the person's input as of the step boundary; fresher inputs
            # (updates) take effect within the step from the moment they arrive (late binding),
            # so a key press acts on the ego within the transport latency, not at the next step.
            changes = self._hold(cmd)
        obs, reward, terminated, truncated, info = self._env_step(cmd.action, changes)
        self._publish(self.view(obs), reward, terminated, truncated, info, cmd.seq, cmd.scene,
                      info.get("applied_action"))
        if self.done:
            self.episodes_done += 1
            log.info("episode %d ended after %d steps: reward %.2f, distance %.1f m%s", self.episode, self.step,
                     self.ep_reward, info.get("distance_travelled", 0.0),
                     " (collision)" if info.get("collision") else "")
            self.metrics.publish(self._values(info), self.steps_total)

    def _values(self, info: dict[str, Any] | None = None) -> dict[str, float]:
        v = {"rollout/env_steps": self.steps_total, "rollout/episodes": self.episodes_done,
             "rollout/episode": self.episode, "transport/rejected/total": self.dec.counter.total,
             "human/late_inputs": self.inputs_late}
        v.update(self.dec.counter.as_metrics())
        if info is not None:  # the finished episode as this worker saw it (cross-check of the learner's metrics)
            v.update({"rollout/last_episode": self.episode, "rollout/last_reward": self.ep_reward,
                      "rollout/last_steps": self.step,
                      "rollout/last_distance_m": float(info.get("distance_travelled", 0.0))})
        if self.rtt_ms:
            arr = np.asarray(self.rtt_ms)
            v.update({"transport/step_rtt_p50_ms": float(np.percentile(arr, 50)),
                      "transport/step_rtt_p99_ms": float(np.percentile(arr, 99))})
        return v

    # -- bus side -------------------------------------------------------------------
    def _serve_scene(self) -> None:
        while (q := self.scene_q.try_recv()) is not None:
            with q:
                q.reply(q.key_expr, msgspec.msgpack.encode({**self.env.scene().to_dict(), "episode": self.episode,
                                                             "env": self._layout}))

    def _accept(self, cmd: ActionCmd) -> bool:
        if cmd.reset:
            return True
        if self.done or cmd.episode != self.episode or cmd.step != self.step:
            log.debug("ignoring command for episode %d step %d (at %d/%d)",
                      cmd.episode, cmd.step, self.episode, self.step)
            return False
        return True

    def run(self, stop: Any) -> int:
        self.reset(0)
        while not stop.is_set():
            for item in self.presence.drain():
                gid = item.key.rsplit("/", 1)[-1]
                (self.gates.add if item.kind == "put" else self.gates.discard)(gid)
            self._serve_scene()
            if self.metrics.due():
                self.metrics.publish(self._values(), self.steps_total)
            if self._stash:
                cmd = self._stash.popleft()
            else:
                spin = max(0.0, self.last_pub + self.cfg.spin_us / 1e6 - time.monotonic()) if self.cfg.spin_us else 0.0
                item = self.cmds.get(timeout=0.001, spin_s=spin)  # short: scene gets are served between waits
                if item is None:
                    if time.monotonic() - self.last_pub > self.cfg.republish_s:
                        self._send()
                    continue
                cmd = self.dec.decode(item.payload, key=item.key)
            if isinstance(cmd, Rejected) or cmd.update or not self._accept(cmd):
                continue  # an update that arrives after its step was taken is stale
            if self.last_obs is not None and not cmd.reset and cmd.source == "rl" and not self._republished:
                self.rtt_ms.append((time.time_ns() - self.last_obs.t_ns) / 1e6)
            if cmd.reset:
                if self.cfg.max_episodes is not None and self.episodes_done >= self.cfg.max_episodes:
                    break
                self.reset(cmd.episode)
            else:
                self.apply(cmd)
        self.metrics.publish(self._values(), self.steps_total)
        if self.ledger is not None:
            self.ledger.close()
        return 0


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(SimConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    stop = stop_on_signals()
    from hiril.env import DriveEnv  # libsumo: imported here, not at module import

    env_cfg = EnvConfig(obs_gaps=cfg.obs_gaps, obs_slots=cfg.obs_slots)
    env = DriveEnv(cfg.scenario, obs=cfg.obs, time_limit_s=cfg.time_limit_s, config=env_cfg)
    ident = cfg.worker_id or default_id("sim")
    node = connect(cfg, "sim", ident)
    try:
        if cfg.inference == "local":
            # The agent is built from the gate's spec when it arrives; torch and the agents load now,
            # before READY, so that a stack that says it is up has workers that can step at once
            # (loading them on the spec cost a loaded 2-core machine most of an 8 s hiril.up --seconds run).
            import hiril.agents  # noqa: F401
            import hiril.gate.decision  # noqa: F401
            from hiril.sim.local_worker import LocalWorker

            try:
                worker: SimWorker = LocalWorker(cfg, node, env)
            except (RuntimeError, ValueError) as exc:  # the --spool-dir file: another process's, or another worker's
                log.error("%s", exc)
                return 2
        else:
            worker = SimWorker(cfg, node, env)
        node.announce()
        announce_ready("sim", ident, cfg.zenoh)
        return worker.run(stop)
    finally:
        node.close()
        env.close()


if __name__ == "__main__":
    sys.exit(main())
