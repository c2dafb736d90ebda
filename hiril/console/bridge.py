"""One browser page = one operator station: :class:`PageStation` bridges a page to the run.

Each page that logs in gets its own Zenoh session, liveliness token and
:class:`hiril.transport.station.StationClient` (kind ``"human"``), so several consoles
(browsers) are several stations, and closing a tab ends its station: the bridge hands
back any lease, then closes the session (the gate revokes on the Handback or, at the
latest, on the liveliness DELETE).

Page -> bridge (dicts from JSON): ``input`` {steer, accel, active, t_ms}, ``handback``,
``ready`` {ready}, ``watch`` {worker}. Bridge -> page (via ``emit``): ``lease``,
``request``, ``roster``, ``road`` (version 2: with the ego's vehicle model and step for the page's
prediction, and a city route's junctions, lanes and stop lines), ``scene`` (with signal states and
the worker's publish time), ``intention``, ``stats``, ``workload``, and for the grid of all live
workers ``thumb`` and ``grid_road`` (a thumbnail's road: a page of version 1 ignores both) (see
docs/console.md).
The station tells the gate which worker it shows (StationStatus.watch), and the gate sends that
worker's Intention (the policy's path ahead, hiril.gate.intention).

Dead-man: ``active`` is true only while the page reports a held key/button; when the
page sends nothing for ``page_timeout_s`` the held control counts as released.
All Zenoh work happens on this object's threads; ``page()`` only sets state.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import msgspec

from hiril.console.city_view import city_layer, signals_for_page
from hiril.console.config import ConsoleConfig
from hiril.console.progress import OperatorStats, RunProgress
from hiril.env.kinematics import VehicleModel
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.messages import (
    EpisodeAbort,
    Intention,
    LeaseGrant,
    LeaseRevoke,
    Metrics,
    Preemption,
    Roster,
    StepObs,
    TakeoverRequest,
    Transition,
    TransitionMessage,
)
from hiril.transport.service import connect
from hiril.transport.session import Node
from hiril.transport.station import StationClient

log = logging.getLogger(__name__)

Emit = Callable[[dict[str, Any]], None]


def clamp_action(steer: object, accel: object) -> tuple[float, float]:
    """[steer, accel] from page values: TypeError unless numbers, NaN -> 0, clipped to [-1, 1]."""
    out = []
    for name, v in (("steer", steer), ("accel", accel)):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TypeError(f"input.{name} must be a number in [-1, 1], got {v!r}")
        f = float(v)
        out.append(0.0 if not math.isfinite(f) else min(1.0, max(-1.0, f)))
    return out[0], out[1]


async def relay_page_messages(ws: Any, handle: Callable[[dict[str, Any]], None],
                              put: Callable[[dict[str, Any]], None]) -> None:
    """Hand each JSON-object text message of the page's WebSocket ``ws`` to ``handle`` until the page
    closes; a message that is not one (or that ``handle`` refuses with ValueError / TypeError) is
    answered with a non-fatal error through ``put``. The run page and the practice page both read
    their pages this way."""
    from aiohttp import WSMsgType

    async for msg in ws:
        if msg.type != WSMsgType.TEXT:
            continue
        try:
            d = json.loads(msg.data)
            if not isinstance(d, dict):
                raise TypeError("a page message must be a JSON object")
            handle(d)
        except (ValueError, TypeError) as exc:
            put({"t": "error", "fatal": False, "message": str(exc)})


def scene_for_page(scene: dict[str, Any]) -> dict[str, Any]:
    """The parts of a Scene dict the page draws (no road: that goes once per episode)."""
    return {k: scene[k] for k in ("t", "step", "ego", "others", "goal_distance", "distance_travelled") if k in scene}


ROAD_MESSAGE_VERSION = 2  # 1: {worker, episode, road}; 2: + vehicle, dt, city (None off the city routes)


def road_for_page(scene: dict[str, Any]) -> dict[str, Any]:
    """The parts of a ``road`` page message a scene with its road gives: the road, the ego's vehicle
    model and step length (the worker's ``env`` layout; the model's defaults for a worker that does not
    send it) for the page's prediction, and the city layer (hiril.console.city_view) or None."""
    env = scene.get("env") if isinstance(scene.get("env"), dict) else {}
    vehicle = env["vehicle"] if isinstance(env.get("vehicle"), dict) else dataclasses.asdict(VehicleModel())
    try:
        city = city_layer(scene["road"], scene)
    except ValueError as exc:
        log.warning("city layer not drawn: %s", exc)
        city = None
    return {"v": ROAD_MESSAGE_VERSION, "road": scene["road"], "vehicle": vehicle,
            "dt": float(env.get("step_length", scene.get("dt", 0.1))), "city": city}


def workload_for_page(values: dict[str, float]) -> dict[str, Any]:
    """The ``workload`` page message from a gate's Metrics values: ``human/station/<id>/<field>``
    grouped by station, and the rolling success rate the effort is measured against."""
    stations: dict[str, dict[str, float]] = {}
    for k, v in values.items():
        parts = k.split("/")
        if len(parts) == 4 and parts[:2] == ["human", "station"]:
            stations.setdefault(parts[2], {})[parts[3]] = v
    return {"t": "workload", "stations": stations, "success_rolling": values.get("human/success_rolling")}


class PageStation:
    """Station of one logged-in page; call :meth:`start`, feed :meth:`page`, end with :meth:`close`."""

    def __init__(self, cfg: ConsoleConfig, station_id: str, operator: str, emit: Emit) -> None:
        self.cfg, self.id, self.operator, self.emit = cfg, station_id, operator, emit
        self.stats, self.progress = OperatorStats(), RunProgress()
        self._lock, self._scene_lock = threading.Lock(), threading.Lock()
        self._action, self._active, self._last_page = (0.0, 0.0), False, time.monotonic()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._watch: str = ""  # worker whose scene the page shows
        self._chosen: str = ""  # worker the page asked to watch
        self._roads: dict[tuple[str, int], dict[str, Any]] = {}  # (worker, episode) -> road_for_page
        self._page_roads: set[tuple[str, int]] = set()  # the roads the page has (view or grid)
        self._sent_road: tuple[str, int] | None = None
        self._need_road: str = ""  # a worker whose scenes arrive without this episode's road yet
        self._du: dict[str, float] = {}
        self._tau: float | None = None
        self._pending: list[str] = []
        self._workers: list[str] = []
        self._obs_scene_at = 0.0  # monotonic time a StepObs last brought the watched worker's scene
        self.node: Node | None = None
        self.client: StationClient | None = None
        self.inputs_from_page = 0

    # -- lifecycle -----------------------------------------------------------------
    def start(self) -> None:
        """Connect (blocking, up to connect_timeout_s), announce the station, start the threads."""
        node = connect(self.cfg, "station", self.id)
        self.node = node
        self.client = StationClient(node, operator=self.operator, kind="human", rank=self.cfg.rank,
                                    input_hz=self.cfg.input_hz)
        self._obs_q = node.subscribe(node.keys.obs_all, capacity=256)
        self._tr_q = node.subscribe(node.keys.transitions_all, capacity=8192)
        self._roster_q = node.subscribe(node.keys.roster, capacity=16)
        self._req_q = node.subscribe(node.keys.takeover_request, capacity=256)
        self._int_q = node.subscribe(node.keys.intention_all, capacity=64)
        self._met_q = node.subscribe(f"{node.keys.root}/metrics/gate/*", capacity=16)
        self._dec_obs = Decoder(StepObs, counter=self.client.counter)
        self._dec_tr = Decoder(TransitionMessage, counter=self.client.counter)
        self._dec_roster = Decoder(Roster, counter=self.client.counter)
        self._dec_req = Decoder(TakeoverRequest, counter=self.client.counter)
        self._dec_int = Decoder(Intention, counter=self.client.counter)
        self._dec_met = Decoder(Metrics, counter=self.client.counter)
        self.client.start()
        for target, name in ((self._run, "bridge"), (self._watch_loop, "watch"), (self._grid_loop, "grid")):
            t = threading.Thread(target=target, name=f"{name}-{self.id}", daemon=True)
            t.start()
            self._threads.append(t)

    def close(self) -> None:
        """Hand back what this page holds, stop the threads, close the session (idempotent)."""
        if self._stop.is_set():
            return
        handed = self.client.handback() if self.client is not None else False  # first: no input after this
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        if self.client is not None:
            if handed:
                time.sleep(0.02)  # the client's thread sends the Handback within one input period
            self.client.close()  # undeclares the liveliness token: the gate revokes at once if it missed it

    # -- from the page (event loop thread) ------------------------------------------
    def page(self, msg: dict[str, Any]) -> None:
        """Apply one page message; TypeError/ValueError for a malformed one (the caller reports it)."""
        kind = msg.get("t")
        assert self.client is not None
        with self._lock:
            self._last_page = time.monotonic()
        if kind == "input":
            action = clamp_action(msg.get("steer"), msg.get("accel"))
            active = msg.get("active")
            if not isinstance(active, bool):
                raise TypeError(f"input.active must be true or false, got {active!r}")
            with self._lock:
                changed = (action, active) != (self._action, self._active)
                self._action, self._active = action, active
            self.inputs_from_page += 1
            self.client.set_input(action, active=active)
            if changed:
                self.client.push()  # a key change goes out now, not at the next heartbeat
        elif kind == "heartbeat":
            pass
        elif kind == "handback":
            self.client.handback()
        elif kind == "ready":
            ready = msg.get("ready")
            if not isinstance(ready, bool):
                raise TypeError(f"ready.ready must be true or false, got {ready!r}")
            self.client.set_ready(ready)
        elif kind == "watch":
            w = msg.get("worker")
            if not isinstance(w, str):
                raise TypeError(f"watch.worker must be a worker id, got {w!r}")
            self._chosen = w
        else:
            raise ValueError(f"unknown page message type {kind!r}")

    # -- bridge thread -----------------------------------------------------------------
    def _lease_events(self, now: float) -> None:
        assert self.client is not None
        for n in self.client.events(timeout=0.0):
            if isinstance(n, LeaseGrant) and n.station == self.id:
                self.stats.granted(now)
                self.emit({"t": "lease", "event": "grant", "worker": n.worker, "epoch": n.epoch, "du": n.du,
                           "preempted_from": n.preempted_from, "reason": n.reason})
            elif isinstance(n, LeaseRevoke) and n.station == self.id:
                self.stats.ended(now)
                self.emit({"t": "lease", "event": "revoke", "worker": n.worker, "epoch": n.epoch, "reason": n.reason})
            elif isinstance(n, Preemption):
                lost = n.from_station == self.id
                if lost:
                    self.stats.ended(now)
                self.emit({"t": "lease", "event": "preempted" if lost else "preempting", "worker": n.worker,
                           "from": n.from_station, "to": n.to_station, "epoch": n.new_epoch})

    def _deadman(self, now: float) -> None:
        assert self.client is not None
        with self._lock:
            stale = self._active and now - self._last_page > self.cfg.page_timeout_s
            if stale:
                self._active = False
            action = self._action
        if stale:  # the page went quiet: the held control counts as released
            self.client.set_input(action, active=False)
            self.client.push()

    def _show_scene(self, worker: str, episode: int, scene: dict[str, Any], t_ns: int | None = None) -> None:
        with self._scene_lock:  # the bridge, the watch and the grid threads all show scenes
            self._show_scene_locked(worker, episode, scene, t_ns)

    def _keep_road(self, worker: str, episode: int, scene: dict[str, Any]) -> dict[str, Any] | None:
        """The page's road of this worker-episode, built from the first scene with a road (under _scene_lock);
        older episodes of the worker are forgotten."""
        key = (worker, episode)
        if key not in self._roads and "road" in scene:
            for old in [k for k in self._roads if k[0] == worker and k[1] < episode]:
                del self._roads[old]
                self._page_roads.discard(old)
            self._roads[key] = road_for_page(scene)
        return self._roads.get(key)

    def _show_scene_locked(self, worker: str, episode: int, scene: dict[str, Any], t_ns: int | None) -> None:
        road = self._keep_road(worker, episode, scene)
        if road is None:  # e.g. leased mid-episode: the road came at step 0; the watch thread fetches it
            self._need_road = worker
            return
        if self._need_road == worker:
            self._need_road = ""
        if self._sent_road != (worker, episode):
            self.emit({"t": "road", "worker": worker, "episode": episode, **road})
            self._sent_road = (worker, episode)
            self._page_roads.add((worker, episode))
        self.emit({"t": "scene", "worker": worker, "episode": episode, "du": self._du.get(worker), "tau": self._tau,
                   "scene": scene_for_page(scene), "signals": signals_for_page(scene), "t_ns": t_ns})

    def _show_thumb(self, worker: str, episode: int, scene: dict[str, Any]) -> None:
        """One grid thumbnail: the worker's scene, its DU, and its road once per episode (``grid_road``,
        unless the main view's ``road`` of that episode went already)."""
        with self._scene_lock:
            road = self._keep_road(worker, episode, scene)
            if road is None or "ego" not in scene:
                return
            if (worker, episode) not in self._page_roads:
                self.emit({"t": "grid_road", "worker": worker, "episode": episode, **road})
                self._page_roads.add((worker, episode))
        self.emit({"t": "thumb", "worker": worker, "episode": episode, "du": self._du.get(worker), "tau": self._tau,
                   "scene": scene_for_page(scene), "signals": signals_for_page(scene)})

    def _take_obs(self) -> None:
        assert self.node is not None
        for it in self._obs_q.drain():
            worker = self.node.keys.chunk(it.key, 1)
            if worker != self._watch:
                continue
            msg = self._dec_obs.decode(it.payload, key=it.key)
            if isinstance(msg, Rejected):
                continue
            if "ego" in msg.scene:
                self._obs_scene_at = time.monotonic()
                self._show_scene(worker, msg.episode, msg.scene, msg.t_ns)

    def _take_intentions(self) -> None:
        assert self.node is not None
        for it in self._int_q.drain():
            if self.node.keys.chunk(it.key, 1) != self._watch:
                continue
            m = self._dec_int.decode(it.payload, key=it.key)
            if not isinstance(m, Rejected):
                self.emit({"t": "intention", "worker": m.worker, "episode": m.episode, "step": m.step, "dt": m.dt,
                           "path": m.path, "du": m.du, "du_at": m.du_at, "tau": m.tau, "every": m.every,
                           "end": m.end})

    def _take_transitions(self) -> None:
        for it in self._tr_q.drain():
            m = self._dec_tr.decode(it.payload, key=it.key)
            if isinstance(m, Rejected):
                continue
            if isinstance(m, EpisodeAbort):
                self.progress.abort(m.worker, m.episode)
                continue
            assert isinstance(m, Transition)
            self.progress.add(m.worker, m.episode, m.delta, m.terminated, m.truncated, dict(m.info), m.reward)
            self._du[m.worker] = m.du_rl
            if m.source == "human" and m.station == self.id:
                self.stats.human_steps += 1

    def _take_roster(self) -> None:
        items = self._roster_q.drain()
        for it in items[-1:]:
            r = self._dec_roster.decode(it.payload, key=it.key)
            if isinstance(r, Rejected):
                continue
            self._pending, self._workers = list(r.pending), list(r.workers)
            if r.tau >= 0:
                self._tau = r.tau
            self.emit({"t": "roster", "me": self.id, "workers": r.workers, "pending": r.pending,
                       "fallback": r.fallback, "tau": self._tau,
                       "stations": [msgspec.structs.asdict(s) for s in r.stations]})
        for it in self._req_q.drain():
            q = self._dec_req.decode(it.payload, key=it.key)
            if not isinstance(q, Rejected):
                self._tau = q.tau
                self._du[q.worker] = q.du
                self.emit({"t": "request", "worker": q.worker, "du": q.du, "tau": q.tau, "reason": q.reason})

    def _take_workload(self) -> None:
        """The gate's per-station workload (hiril.metrics.OperatorWorkload, in its Metrics) for the page."""
        items = self._met_q.drain()
        for it in items[-1:]:
            m = self._dec_met.decode(it.payload, key=it.key)
            if not isinstance(m, Rejected):
                self.emit(workload_for_page(m.values))

    def _pick_watch(self) -> None:
        assert self.client is not None
        lease = self.client.lease
        live = self._workers
        if lease is not None:
            self._watch = lease.worker
        elif self._chosen and self._chosen in live:
            self._watch = self._chosen
        elif self._pending:
            self._watch = self._pending[0]
        elif self._watch not in live and live:
            self._watch = live[0]
        self.client.set_watch(self._watch)  # the gate sends this worker's Intention

    def _run(self) -> None:
        next_stats = 0.0
        while not self._stop.wait(0.005):
            now = time.monotonic()
            self._lease_events(now)
            self._deadman(now)
            self._take_roster()
            self._pick_watch()
            self._take_transitions()
            self._take_obs()
            self._take_intentions()
            self._take_workload()
            if now >= next_stats:
                next_stats = now + 0.25
                self.emit({"t": "stats", "station": self.id, "operator": self.operator,
                           **self.stats.to_dict(now), "progress": self.progress.to_dict()})

    # -- watch thread: the scene of a worker this page does not drive ------------------
    def _watch_loop(self) -> None:
        assert self.node is not None and self.client is not None
        if self.cfg.watch_hz <= 0:
            return
        period = 1.0 / self.cfg.watch_hz
        while not self._stop.wait(period):
            worker = self._watch
            if self._need_road:
                worker = self._need_road  # one scene get brings the road (held worker included)
            elif not worker or self.client.lease is not None:
                continue  # the held worker's StepObs carry its scene every step
            elif time.monotonic() - self._obs_scene_at < 2 * period:
                continue  # the gate asks for this worker's scenes itself (to go with its Intention)
            for episode, d in self._get_scenes(worker):
                if worker == self._need_road or (self.client.lease is None and worker == self._watch):
                    self._show_scene(worker, episode, d)

    def _get_scenes(self, worker: str) -> Iterator[tuple[int, dict]]:
        """Ask ``worker`` for its scene (a Zenoh get, 0.5 s at most): (episode, scene dict) of each
        reply that decodes; a bad reply is logged and skipped."""
        assert self.node is not None
        for blob in self.node.get(self.node.keys.scene(worker), timeout_s=0.5):
            try:
                d = msgspec.msgpack.decode(blob)
                episode = int(d["episode"])
            except (msgspec.DecodeError, KeyError, TypeError, ValueError) as exc:
                log.warning("bad scene reply from %s: %s", worker, exc)
                continue
            yield episode, d

    # -- grid thread: a thumbnail of every live worker ------------------------------------
    def _grid_loop(self) -> None:
        assert self.node is not None
        if self.cfg.grid_hz <= 0:
            return
        period = 1.0 / self.cfg.grid_hz
        while not self._stop.wait(period):
            for worker in list(self._workers):
                if self._stop.is_set():
                    return
                for episode, d in self._get_scenes(worker):
                    self._show_thumb(worker, episode, d)
