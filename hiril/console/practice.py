"""Practice mode: a local env, no run attached (docs/console.md, "Practice first").

``python -m hiril.console --practice`` (or ``/practice`` on any console) gives each page its own
:class:`hiril.env.DriveEnv` in the console's process, stepped at wall-clock pace (10 steps/s) by
a thread of its own. Nothing of it reaches a run: practice opens no Zenoh session and writes no
transition, so its steps cannot reach any learner.

The car drives itself until the alert rule fires, then asks the person, as the gate does. It is
driven by the *autopilot*, a stand-in for a policy that needs help (it keeps its lane's centre and
the expert's desired speed, and does not look at the traffic), or with ``--practice-checkpoint PATH``
by that checkpoint's greedy policy pi(s) (in a child process that holds torch,
hiril.console.policy_child). The rules (``--practice-alert``):

* ``--practice-alert danger`` (default): the rule of the simulated IARL operator
  (:meth:`hiril.operators.models.DangerMonitor.danger`): time to collision with the leader in the
  ego's lane under ``ttc_s`` (2 s), or a bumper gap under 2 m, or the ego's edge within 0.4 m of
  the road's, or the heading 0.35 rad off the road's;
* ``always``: every step asks (as a gate with tau_risk = 0 does; the browser test uses it);
* ``du`` (needs ``--practice-checkpoint``): DU(s, pi(s)) of the checkpoint's agent (Eq. (16), its NumPy
  critic mirror) above the checkpoint's tau_risk, the gate's rule (Eq. (23)).

Then the controls are the console's: driving keys or a gamepad drive while held (dead-man);
released, the fallback brakes ([0, -1]); released for ``release_s`` (1 s, the gate's lease timeout
with the console) or handed back (H), the autopilot drives again. At the episode's end the page
gets a score (:class:`Score`).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from aiohttp import web

from hiril.console.bridge import clamp_action, relay_page_messages, scene_for_page
from hiril.console.config import ConsoleConfig
from hiril.gate.arbitration import ArbitrationConfig
from hiril.operators.expert import ExpertConfig, idm_accel, pure_pursuit_steer
from hiril.operators.models import DangerMonitor

log = logging.getLogger(__name__)

ALERTS = ("danger", "always", "du")
FALLBACK = (0.0, -1.0)
"""What the car does while the alert is up and nothing is held: the gate's safe fallback, full brake."""
LANE_KEPT_M = 0.5
"""A step the person drove keeps the lane when |lateral offset from the lane centre| is at most this (m)."""


@dataclass(frozen=True)
class PracticeRules:
    """How practice drives and asks (:meth:`from_config`: the console's --practice-* flags)."""

    scenario: str
    seed: int
    """Episode k of a page resets with seed + k."""
    alert: str
    """One of :data:`ALERTS` (the module docstring)."""
    checkpoint: str = ""
    """A checkpoint whose greedy policy drives instead of the autopilot ("" = the autopilot)."""
    release_s: float = ArbitrationConfig.deadman_grace_s
    """Released this long during a takeover: the autopilot takes the car back (the gate's dead-man revoke)."""
    input_timeout_s: float = ConsoleConfig.page_timeout_s
    """A page silent this long counts as released (the console's --page-timeout-s)."""

    def __post_init__(self) -> None:
        if self.alert not in ALERTS:
            raise ValueError(f"--practice-alert must be one of {ALERTS}, got {self.alert!r}")
        if self.alert == "du" and not self.checkpoint:
            raise ValueError("--practice-alert du needs a policy to score: give --practice-checkpoint PATH")

    @classmethod
    def from_config(cls, cfg: ConsoleConfig) -> PracticeRules:
        return cls(cfg.practice_scenario, cfg.practice_seed, cfg.practice_alert, cfg.practice_checkpoint,
                   input_timeout_s=cfg.page_timeout_s)


@dataclass
class Score:
    """One practice episode: how it ended and how the person did."""

    episode: int
    seed: int
    end: str
    """collision, off_road, success or timeout."""
    time_s: float
    distance_m: float
    alerts: int
    """Takeovers asked for."""
    answered: int
    """Of those, answered with a held driving key / gamepad dead-man."""
    reaction_s_mean: float | None
    """Alert -> first held input, mean over the answered ones (s)."""
    seconds_in_control: float
    """Steps the person drove (held input) x the step length."""
    fallback_s: float
    """Seconds the alert was up with nothing held (the car braked)."""
    lane_offset_mean_m: float | None
    """Mean |lateral offset from the lane centre| over the person's steps (m)."""
    lane_kept: float | None
    """Share of the person's steps with |lateral offset| <= LANE_KEPT_M."""
    collisions: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


Policy = Callable[[np.ndarray], tuple[list[float], float, "float | None"]]
"""obs -> (greedy pi(s), DU(s, pi(s)), tau_risk): a checkpoint's policy (hiril.console.policy_child.act)."""


def autopilot(scene: Any, cfg: ExpertConfig) -> list[float]:
    """The practice car's own driving: the lane centre and the desired speed, blind to the traffic."""
    road, ego = scene.road, scene.ego
    target_d = road.lane_offsets[min(ego.lane_index, road.num_lanes - 1)]
    steer = pure_pursuit_steer(scene, target_d, cfg.lateral, cfg.vehicle)
    accel = cfg.vehicle.accel_command(idm_accel(ego.speed, None, 0.0, cfg.longitudinal))
    return [steer, accel]


@dataclass
class _Tally:
    alerts: int = 0
    answered: int = 0
    reactions: list[float] = field(default_factory=list)
    human_steps: int = 0
    fallback_steps: int = 0
    offsets: list[float] = field(default_factory=list)


class PracticeSession:
    """One page's practice: env, autopilot, alert rule, score. :meth:`step` advances one env step
    (the caller paces it); ``emit`` gets the page messages (road, scene, lease, score)."""

    def __init__(self, rules: PracticeRules, emit: Callable[[dict[str, Any]], None],
                 env_factory: Callable[[], Any] | None = None, policy: Policy | None = None) -> None:
        self.rules, self.emit, self.policy = rules, emit, policy
        self.du: float | None = None
        self.tau: float | None = None
        self.decisions: list[tuple[int, float, float, bool]] = []
        """(step, DU, tau, asked) of every step the policy drove or was asked to (with a policy)."""
        self._env_factory = env_factory
        self.env: Any = None
        self.expert = ExpertConfig()
        self.monitor = DangerMonitor()
        self.episode = -1
        self.done = True
        self.input = {"steer": 0.0, "accel": 0.0, "active": False}
        self.input_t = -math.inf
        self.handback = False
        self.scores: list[Score] = []

    def open(self) -> None:
        if self.env is None:
            if self._env_factory is not None:
                self.env = self._env_factory()
            else:
                from hiril.env import DriveEnv

                self.env = DriveEnv(self.rules.scenario)

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None

    def set_input(self, steer: float, accel: float, active: bool, now: float) -> None:
        self.input = {"steer": steer, "accel": accel, "active": bool(active)}
        self.input_t = now

    def start(self, now: float) -> None:
        """A new episode (the next seed)."""
        self.open()
        self.episode += 1
        seed = self.rules.seed + self.episode
        self.obs, _ = self.env.reset(seed=seed)
        self.seed, self.done, self.t0 = seed, False, now
        self.driver = "auto"  # auto | you (the alert is up: the person drives, or the fallback brakes)
        self.alert_t = self.released_t = 0.0
        self.reacted = False
        self.tally = _Tally()
        self.monitor.reset()
        scene = self.env.scene()
        self.scene = scene
        self.emit({"t": "road", "worker": "practice", "episode": self.episode, "road": scene.road.to_dict()})
        self._send_scene(None)

    def _wants_human(self, scene: Any) -> str | None:
        if self.rules.alert == "always":
            return "always"
        if self.rules.alert == "du":
            if self.tau is None:
                raise ValueError(f"{self.rules.checkpoint} holds no tau_risk (e.g. best.pt of a budget run): use "
                                 "last.pt, or --practice-alert danger")
            return "du" if self.du > self.tau else None
        return "danger" if self.monitor.danger(scene) else None

    def step(self, now: float) -> None:
        """One env step: who drives, the action, the step, the scene (and the score at the end)."""
        if self.done:
            return
        scene, r, tl = self.scene, self.rules, self.tally
        held = self.input["active"] and now - self.input_t <= r.input_timeout_s
        if self.driver == "you" and (self.handback or (not held and now - self.released_t >= r.release_s - 1e-9)):
            self.emit({"t": "lease", "event": "revoke", "worker": "practice",
                       "reason": "handback" if self.handback else "deadman"})
            self.driver = "auto"
        self.handback = False
        a_pi = None
        if self.policy is not None:
            a_pi, self.du, self.tau = self.policy(self.obs)
        why = self._wants_human(scene) if self.driver == "auto" else None
        if self.policy is not None and self.driver == "auto":
            self.decisions.append((scene.step, self.du, self.tau, why is not None))
        if why is not None:
            self.driver, self.alert_t, self.released_t, self.reacted = "you", now, now, False
            tl.alerts += 1
            self.emit({"t": "lease", "event": "grant", "worker": "practice", "epoch": tl.alerts, "du": 0.0,
                       "reason": why})
        if self.driver == "you":
            if held:
                action = [self.input["steer"], self.input["accel"]]
                tl.human_steps += 1
                tl.offsets.append(abs(scene.ego.lateral_offset))
                if not self.reacted:
                    self.reacted = True
                    tl.answered += 1
                    tl.reactions.append(max(self.input_t - self.alert_t, 0.0))
                self.released_t = now
            else:
                action = list(FALLBACK)
                tl.fallback_steps += 1
        else:
            action = a_pi if a_pi is not None else autopilot(scene, self.expert)
        self.obs, _, terminated, truncated, info = self.env.step(np.asarray(action, dtype=np.float32))
        self.scene = self.env.scene()
        self._send_scene(action)
        if terminated or truncated:
            self.done = True
            self._finish(info)

    def _send_scene(self, action: list[float] | None) -> None:
        self.emit({"t": "scene", "worker": "practice", "episode": self.episode, "du": self.du, "tau": self.tau,
                   "driver": self.driver,
                   "action": action, "scene": scene_for_page(self.scene.to_dict())})

    def _finish(self, info: dict[str, Any]) -> None:
        tl, dt = self.tally, self.env.cfg.step_length
        end = ("collision" if info.get("collision") else "off_road" if info.get("off_road")
               else "success" if info.get("success") else "timeout")
        sc = Score(episode=self.episode, seed=self.seed, end=end, time_s=round(self.scene.t, 3),
                   distance_m=round(float(info.get("distance_travelled", 0.0)), 2), alerts=tl.alerts,
                   answered=tl.answered,
                   reaction_s_mean=round(float(np.mean(tl.reactions)), 3) if tl.reactions else None,
                   seconds_in_control=round(tl.human_steps * dt, 3), fallback_s=round(tl.fallback_steps * dt, 3),
                   lane_offset_mean_m=round(float(np.mean(tl.offsets)), 3) if tl.offsets else None,
                   lane_kept=round(float(np.mean([o <= LANE_KEPT_M for o in tl.offsets])), 3) if tl.offsets
                   else None, collisions=int(bool(info.get("collision"))))
        self.scores.append(sc)
        totals = {"episodes": len(self.scores), "collisions": sum(s.collisions for s in self.scores),
                  "successes": sum(s.end == "success" for s in self.scores)}
        self.emit({"t": "score", "score": sc.to_dict(), "totals": totals})
        log.info("practice episode %d (seed %d) ended: %s", sc.episode, sc.seed, sc)


class PracticeRunner:
    """Steps a :class:`PracticeSession` every env step of wall-clock time on a thread of its own;
    the page's messages (``page``) are applied between steps."""

    def __init__(self, session: PracticeSession) -> None:
        self.session = session
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="practice", daemon=True)

    def begin(self) -> None:
        with self._lock:
            self.session.open()
        self._thread.start()

    def page(self, d: dict[str, Any]) -> None:
        """A page message: start, input {steer, accel, active}, handback. TypeError / ValueError when malformed."""
        kind, now = d.get("t"), time.monotonic()
        with self._lock:
            if kind == "input":
                steer, accel = clamp_action(d.get("steer"), d.get("accel"))  # the console's checks
                self.session.set_input(steer, accel, bool(d.get("active")), now)
            elif kind == "start":
                if self.session.done:
                    self.session.start(now)
            elif kind == "handback":
                self.session.handback = True
            else:
                raise ValueError(f"practice: unknown message type {kind!r} (start, input, handback)")

    def _run(self) -> None:
        dt = 0.1
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                if self.session.env is not None:
                    dt = self.session.env.cfg.step_length
                try:
                    self.session.step(time.monotonic())
                except Exception:  # noqa: BLE001 - a failed step ends practice for this page, said on it
                    log.exception("practice step failed")
                    self.session.emit({"t": "error", "fatal": True, "message": "practice step failed (see the log)"})
                    return
            next_t = max(next_t + dt, time.monotonic() - dt)  # catch up at most one step after a stall
            self._stop.wait(max(next_t - time.monotonic(), 0.0))

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5)
        with self._lock:
            self.session.close()


# -- the page's WebSocket: /practice/ws ------------------------------------------------------------
PRACTICE_HTML = Path(__file__).parent / "static" / "practice.html"


class PracticePages:
    """``/practice`` (the page) and ``/practice/ws`` of a :class:`hiril.console.server.ConsoleServer`: the
    same hello as the run's page (token or session), then ``start`` / ``input`` / ``handback``."""

    def __init__(self, server: Any, rules: PracticeRules) -> None:
        self.server, self.rules = server, rules
        self.runners: dict[int, PracticeRunner] = {}
        self.child: Any = None
        if rules.checkpoint:  # the policy runs in a child process that holds torch (hiril.console.policy_child)
            from hiril.console.policy_child import TorchChild

            self.child = TorchChild()

    def _policy(self) -> Policy | None:
        if self.child is None:
            return None
        from hiril.console.policy_child import act

        child, ckpt = self.child, self.rules.checkpoint
        return lambda obs: child.call(act, ckpt, np.asarray(obs, dtype=np.float32).tolist())

    def routes(self) -> list[web.RouteDef]:
        return [web.get("/practice", self._page), web.get("/practice/ws", self._ws)]

    async def _page(self, _req: web.Request) -> web.FileResponse:
        return web.FileResponse(PRACTICE_HTML)

    async def _ws(self, req: web.Request) -> web.StreamResponse:
        from hiril.console.server import same_origin

        if not same_origin(req.headers.get("Origin"), req.host):
            raise web.HTTPForbidden(text="cross-origin WebSocket refused")
        srv = self.server
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=1 << 16)
        await ws.prepare(req)
        operator = await srv._hello(ws, srv._session(req))
        if operator is None:
            return ws
        if len(self.runners) >= srv.cfg.max_consoles:
            await srv._refuse(ws, 4429, f"this console runs at most {srv.cfg.max_consoles} practice pages")
            return ws
        loop = asyncio.get_running_loop()
        outbox: asyncio.Queue[dict[str, Any]] = asyncio.Queue(256)

        def put(msg: dict[str, Any]) -> None:
            if outbox.full() and msg.get("t") == "scene":
                return  # a slow page misses frames, never a lease notice or its score
            outbox.put_nowait(msg)

        runner = PracticeRunner(PracticeSession(self.rules, lambda m: loop.call_soon_threadsafe(put, m),
                                                policy=self._policy()))
        try:
            await loop.run_in_executor(None, runner.begin)
        except Exception as exc:  # noqa: BLE001 - the env could not start: the page says why
            log.exception("practice env failed to start")
            await srv._refuse(ws, 1011, f"the practice env failed to start: {exc}")
            return ws
        key = id(runner)
        self.runners[key] = runner
        srv.sockets.add(ws)
        log.info("practice page of %s opened (scenario %s)", operator, self.rules.scenario)
        sender = asyncio.create_task(srv._send(ws, outbox))
        try:
            await ws.send_str(json.dumps({"t": "welcome", "station": "practice", "operator": operator,
                                          "practice": {"scenario": self.rules.scenario, "alert": self.rules.alert}}))
            await relay_page_messages(ws, runner.page, put)
        finally:
            sender.cancel()
            srv.sockets.discard(ws)
            self.runners.pop(key, None)
            await loop.run_in_executor(None, runner.close)
            log.info("practice page of %s closed", operator)
        return ws

    async def close(self) -> None:
        loop = asyncio.get_running_loop()
        for runner in list(self.runners.values()):
            await loop.run_in_executor(None, runner.close)
        self.runners.clear()
        if self.child is not None:
            self.child.close()
