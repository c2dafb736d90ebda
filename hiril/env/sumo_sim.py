"""The SUMO simulation behind one DriveEnv: start, fast reset, ego placement, context reads.

Two backends run the same SUMO (same version, same options) behind one API, because a
libsumo module and a traci connection have the same functions (``api.vehicle.moveToXY``,
``api.simulationStep``, ...):

* ``"libsumo"``: SUMO linked into this process; the fast one, but libsumo holds one
  simulation per process, so at most one libsumo :class:`SumoSim` may be live.
* ``"traci"``: a ``sumo`` child process (the eclipse-sumo wheel's, else ``sumo`` on PATH)
  driven over one loopback TCP connection with its own traci label; any number per
  process, each call a round trip (bench/env.py measures the cost).
* ``"auto"`` (EnvConfig's default): libsumo while its slot is free, else traci, so the
  first env of a process is the fast one and a second (gymnasium's check_env, a
  SyncVectorEnv) still works. Closing a libsumo sim frees the slot.

Doubles cross traci's socket as 8-byte IEEE values, so the two backends give identical
trajectories (tests/env/test_backends.py).  Reset does not reload SUMO: it removes every
vehicle and re-adds the episode's ones (inserted at rest, then given their speed with
setPreviousSpeed, so insertion never fails on speed), several times faster than
simulation.loadState or simulation.load (bench/env.py, docs/benchmarks.md).  SUMO itself is
deterministic here (vTypes have speedDev 0, IDM has no noise), so an episode depends
only on the placements, which the env draws from its seeded generator.
"""

from __future__ import annotations

import importlib.util
import itertools
import logging
import math
import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from typing import IO, Any

from hiril.env.scenario import ScenarioSpec
from hiril.env.traffic import Placement

log = logging.getLogger(__name__)

EGO_ID = "ego"
BACKENDS = ("auto", "libsumo", "traci")
_LIBSUMO_OWNER: SumoSim | None = None
_TRACI_LABELS = itertools.count()
TRACI_START_TIMEOUT_S = 30.0
"""Longest wait for a sumo child to accept its TraCI connection (it takes ~0.1 s on an idle machine)."""
TRACI_CLOSE_TIMEOUT_S = 5.0
"""Longest wait for a sumo child to exit after close; then it is killed."""

# libsumo constants (libsumo.constants), inlined so that importing this module stays cheap.
VAR_SPEED, VAR_POSITION, VAR_ANGLE, VAR_TYPE, VAR_LANE_INDEX = 0x40, 0x42, 0x43, 0x4F, 0x52
CMD_GET_VEHICLE_VARIABLE = 0xA4
CONTEXT_VARS = [VAR_POSITION, VAR_ANGLE, VAR_SPEED, VAR_LANE_INDEX, VAR_TYPE]


def base_type(type_id: str) -> str:
    """The vType of a vehicle SUMO reports as ``type_id``: a vehicle given its own desired speed
    (setMaxSpeed) runs on SUMO's copy of its type, named "<type>@<vehicle>"."""
    return type_id.split("@", 1)[0]


def sumo_command(spec: ScenarioSpec, step_length: float) -> list[str]:
    """SUMO options: collisions warn (episode logic is ours), no gaps, no teleports."""
    return [
        "sumo", "-n", str(spec.network), "-a", str(spec.additional),
        "--step-length", f"{step_length}",
        "--collision.action", "warn", "--collision.mingap-factor", "0", "--collision.check-junctions", "true",
        "--time-to-teleport", "-1", "--no-step-log", "true", "--no-warnings", "true",
        "--seed", "0", "--begin", "0",
    ]


CITY_TELEPORT_S = 300
"""City demand: a background vehicle stuck this long is teleported (SUMO's default), so a gridlock of real
demand clears; the paper's scenarios never teleport."""
SUBLANE_RESOLUTION_M = 0.8
CITY_CLEAR_BEHIND_M = (60.0, 150.0, 150.0, 150.0, 150.0)
"""Before the ego is inserted, vehicles on its lane this far behind it (and 15 m ahead) are removed; the later
ranges are tried, with the demand's vehicles still waiting to depart on the ego's first edge removed too, when
SUMO refuses the insertion (a fast follower that could not stop, a car departing into the ego's place). Where
the ego's first edge is the network's boundary, a demand car can depart there in the very step the ego is
inserted (C1, seed 10025: refused twice), so a few attempts, each one step later; an insertion that works the
first time is unchanged."""
"""--lateral-resolution when a city demand asks for SL2015 (SUMO's sublane model)."""


def city_command(spec: ScenarioSpec, step_length: float, begin: float = 0.0, seed: int = 0) -> list[str]:
    """SUMO options of a city spec: its network, the ego's vType, the demand's route file (its own vTypes,
    SUMO's lane-change model), from simulation time ``begin`` with SUMO seed ``seed``."""
    assert spec.city is not None
    cmd = ["sumo", "-n", str(spec.network), "-a", str(spec.additional), "--step-length", f"{step_length}",
           "--collision.action", "warn", "--collision.mingap-factor", "0", "--collision.check-junctions", "true",
           "--no-step-log", "true", "--no-warnings", "true", "--seed", str(int(seed)), "--begin", f"{begin:.1f}"]
    demand = spec.city.demand
    if demand is None:
        return [*cmd, "--time-to-teleport", "-1"]
    cmd += ["-r", str(demand.routes), "--time-to-teleport", str(CITY_TELEPORT_S), "--ignore-route-errors", "true",
            "--scale", f"{demand.scale}"]
    if demand.lane_change_model == "SL2015":
        cmd += ["--lateral-resolution", f"{SUBLANE_RESOLUTION_M}"]
    return cmd


def sumo_binary() -> tuple[str, str | None]:
    """(path of the ``sumo`` executable, its SUMO_HOME or None): the eclipse-sumo wheel's, else ``sumo`` on PATH.

    The wheel is located without importing it (its import sets SUMO_HOME in this process).
    """
    found = importlib.util.find_spec("sumo")
    for home in (found.submodule_search_locations or []) if found is not None else []:
        for name in ("sumo", "sumo.exe"):
            exe = Path(home) / "bin" / name
            if exe.is_file() and os.access(exe, os.X_OK):
                return str(exe), str(home)
    on_path = shutil.which("sumo")
    if on_path is None:
        raise RuntimeError("backend 'traci' runs SUMO's `sumo` executable and found none: install the eclipse-sumo "
                           "wheel (pip install eclipse-sumo, a dependency of hiril) or put `sumo` on PATH")
    return on_path, None


def _free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """Wait (bounded) for a sumo child to exit; kill it if it does not."""
    try:
        proc.wait(timeout=TRACI_CLOSE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        log.warning("sumo (pid %d) did not exit within %.0f s of close; killing it", proc.pid, TRACI_CLOSE_TIMEOUT_S)
        proc.kill()
        proc.wait(timeout=TRACI_CLOSE_TIMEOUT_S)


def _handshake(proc: subprocess.Popen, port: int, label: str, deadline: float) -> Any | None:
    """The traci connection (under ``label``) to ``proc`` once it has answered; None if it exited first.

    TimeoutError when ``deadline`` (time.monotonic) passes with sumo still running.
    """
    from traci import connect
    from traci.exceptions import FatalTraCIError, TraCIException

    while proc.poll() is None:
        if time.monotonic() > deadline:
            raise TimeoutError
        try:  # one try per call (numRetries=0): the waiting is ours, bounded and silent
            conn = connect(port, numRetries=0, host="127.0.0.1", proc=proc, label=label)
        except (FatalTraCIError, TraCIException):  # not listening yet, or exited
            time.sleep(0.01)
            continue
        # sumo listens before it loads the network, and answers once loaded or hangs up; a process
        # that took the port before sumo could may never answer. traci has no public timeout.
        conn._socket.settimeout(max(deadline - time.monotonic(), 0.05))
        try:
            conn.getVersion()
        except Exception:  # noqa: BLE001 - hung up, timed out, or not speaking TraCI: poll and deadline decide
            conn.close(wait=False)  # its socket is closed already; this unregisters the label
            continue
        conn._socket.settimeout(None)
        return conn
    return None


def start_traci(cmd: list[str], label: str, timeout_s: float = TRACI_START_TIMEOUT_S,
                attempts: int = 3) -> tuple[Any, subprocess.Popen, IO[bytes]]:
    """Start ``sumo`` (cmd[1:] are its options) on a free loopback port and connect to it under ``label``.

    Returns (traci connection, the child process, its stderr file).  This is traci.start
    with bounded waits (traci.start retries for up to 60 s and prints each retry): at most
    ``timeout_s`` per attempt.  A port taken between picking it and sumo binding it makes
    sumo exit; that is retried on a new port, ``attempts`` times in all.
    """
    exe, home = sumo_binary()
    env = None if home is None or os.environ.get("SUMO_HOME") else {**os.environ, "SUMO_HOME": home}
    argv = [exe, *cmd[1:]]
    attempt = 1
    while True:
        port = _free_loopback_port()
        stderr = tempfile.TemporaryFile()
        proc = subprocess.Popen([*argv, "--remote-port", str(port)], stdout=subprocess.DEVNULL, stderr=stderr,
                                env=env)
        try:
            conn = _handshake(proc, port, label, time.monotonic() + timeout_s)
        except TimeoutError:
            proc.kill()
            _stop(proc)
            stderr.close()
            raise RuntimeError(f"sumo did not answer on 127.0.0.1:{port} within {timeout_s:.0f} s; "
                               f"command: {' '.join(argv)}") from None
        if conn is not None:
            return conn, proc, stderr
        stderr.seek(0)
        text = stderr.read().decode(errors="replace").strip()
        stderr.close()
        if "Unable to create listening socket" in text and attempt < attempts:
            log.debug("sumo could not listen on port %d (%s); retrying on another", port, text)
            attempt += 1
            continue
        raise RuntimeError(f"sumo exited with status {proc.returncode} before the simulation started: "
                           f"{text or '(no output)'}; command: {' '.join(argv)}")


class SumoSim:
    """A live SUMO simulation on one backend; :meth:`close` (or the owning env's close) frees it.

    backend: "auto", "libsumo" or "traci" (module docstring); :attr:`backend` is the one taken.
    """

    def __init__(self, spec: ScenarioSpec, step_length: float, context_range_m: float,
                 backend: str = "auto") -> None:
        global _LIBSUMO_OWNER
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "libsumo" and _LIBSUMO_OWNER is not None:
            raise RuntimeError(
                "backend='libsumo' asked for, but another DriveEnv (SumoSim) of this process holds libsumo, which "
                "runs one simulation per process: use backend='traci' or 'auto' (libsumo for the first env, traci "
                "for the rest), or close the other env first")
        self.spec = spec
        self.context_range_m = context_range_m
        self.closed = False
        self.label: str | None = None  # the traci connection's label (backend "traci")
        self._clock: tuple[float, int] | None = None  # (start time, steps) once a city reset reloaded over traci
        self._proc: subprocess.Popen | None = None
        self._stderr: IO[bytes] | None = None
        self.step_length = step_length
        cmd = sumo_command(spec, step_length) if spec.city is None else city_command(spec, step_length)
        if backend == "libsumo" or (backend == "auto" and _LIBSUMO_OWNER is None):
            import libsumo  # first env construction is where libsumo gets imported

            libsumo.start(cmd)
            self._api: Any = libsumo
            self.backend = "libsumo"
            _LIBSUMO_OWNER = self
        else:
            self.label = f"hiril-{os.getpid()}-{next(_TRACI_LABELS)}"
            self._api, self._proc, self._stderr = start_traci(cmd, self.label)
            self.backend = "traci"
        log.debug("SUMO started on %s for scenario %s", self.backend, spec.name)

    def reset(self, ego: Placement, ego_length: float, others: list[Placement], lengths: dict[str, float]) -> None:
        """Replace all vehicles by the episode's placements (inserted after one SUMO step)."""
        api = self._api
        for vid in api.vehicle.getIDList():
            api.vehicle.remove(vid)
        for vid in api.simulation.getPendingVehicles():
            api.vehicle.remove(vid)
        for p in [ego, *others]:
            length = ego_length if p is ego else lengths[p.type]
            api.vehicle.add(p.id, self.spec.route, p.type, depart="now", departLane=str(p.lane),
                            departPos=f"{p.s + 0.5 * length:.3f}", departSpeed="0")
        api.simulationStep()
        present = set(api.vehicle.getIDList())
        missing = [p.id for p in [ego, *others] if p.id not in present]
        if missing:
            raise RuntimeError(f"{self.spec.path}: SUMO refused to insert {missing} (overlap or unsafe gap); "
                               "space the traffic further apart in the spec")
        for p in others:
            if p.max_speed is not None:
                api.vehicle.setMaxSpeed(p.id, p.max_speed)  # this driver's IDM desired speed
        for p in [ego, *others]:
            # Inserted at rest (always accepted when not overlapping), then given its initial speed
            # as if it had driven it last step, so IDM continues from there.
            api.vehicle.setPreviousSpeed(p.id, p.speed)
        for p in others:
            api.vehicle.setLaneChangeMode(p.id, 0)  # traffic keeps its lane; car following is IDM
        api.vehicle.setSpeedMode(EGO_ID, 32)
        api.vehicle.setLaneChangeMode(EGO_ID, 0)
        api.vehicle.subscribeContext(EGO_ID, CMD_GET_VEHICLE_VARIABLE, self.context_range_m, CONTEXT_VARS)

    def reset_city(self, ego: Placement, ego_length: float, edges: list[str], lane_id: str, begin: float,
                   seed: int) -> None:
        """City episode: reload SUMO at ``begin - warmup`` with SUMO seed ``seed``, simulate the warm-up,
        clear the ego's start (vehicles on its lane within 30 m behind / 15 m ahead are removed) and
        insert the ego on route ``edges`` (lane ``lane_id`` of the first edge, centre at ``ego.s``)."""
        spec = self.spec
        assert spec.city is not None
        demand = spec.city.demand
        warmup = demand.warmup_s if demand is not None else 0.0
        api = self._api
        api.load(city_command(spec, self.step_length, begin - warmup, seed)[1:])
        if self.backend == "traci":  # after a load over traci, simulationStep() (target 0) no longer steps
            self._clock = (begin - warmup, 0)
        for _ in range(int(round(warmup / self.step_length))):
            self.step()
        api.route.add("hiril_ego_route", edges)
        front = ego.s + 0.5 * ego_length
        for behind in CITY_CLEAR_BEHIND_M:  # a follower must be able to stop behind the standing ego
            for vid in api.lane.getLastStepVehicleIDs(lane_id):
                if front - ego_length - behind <= api.vehicle.getLanePosition(vid) <= front + 15.0:
                    api.vehicle.remove(vid)
            api.vehicle.add(EGO_ID, "hiril_ego_route", EGO_ID, depart="now", departLane=lane_id.rsplit("_", 1)[1],
                            departPos=f"{front:.3f}", departSpeed="0")
            self.step()
            if EGO_ID in api.vehicle.getIDList():
                break
            api.vehicle.remove(EGO_ID)  # still pending: drop it and clear further back
            for vid in api.simulation.getPendingVehicles():  # and the queue that departs where the ego starts
                if tuple(api.vehicle.getRoute(vid))[:1] == (edges[0],):
                    api.vehicle.remove(vid)
        else:
            raise RuntimeError(f"{spec.path}: SUMO refused to insert the ego on {lane_id} at {front:.1f} m; "
                               "move 'ego.s' or pick another lane")
        api.vehicle.setPreviousSpeed(EGO_ID, ego.speed)
        api.vehicle.setSpeedMode(EGO_ID, 32)
        api.vehicle.setLaneChangeMode(EGO_ID, 0)
        api.vehicle.subscribeContext(EGO_ID, CMD_GET_VEHICLE_VARIABLE, self.context_range_m, CONTEXT_VARS)

    def vtype_size(self, type_id: str) -> tuple[float, float, str]:
        """(length, width, vClass) of a vType SUMO knows (a demand's own types)."""
        vt = self._api.vehicletype
        return vt.getLength(type_id), vt.getWidth(type_id), vt.getVehicleClass(type_id)

    def signal_state(self, tls_id: str) -> str:
        """The traffic light's current state string, one character per link (SUMO's r/y/g/G/u/o/O/s)."""
        return self._api.trafficlight.getRedYellowGreenState(tls_id)

    def move_ego(self, x: float, y: float, heading: float, speed: float, length: float, lane: int,
                 keep_route: int = 2) -> None:
        """Place the ego (centre x, y, heading rad) with moveToXY; SUMO uses the front bumper.

        keep_route 2 (the paper's road) maps onto any lane; 1 (city routes) onto the ego's route only, so a
        car in a junction is never put onto a crossing street."""
        xf = x + 0.5 * length * math.cos(heading)
        yf = y + 0.5 * length * math.sin(heading)
        angle = 90.0 - math.degrees(heading)
        self._api.vehicle.moveToXY(EGO_ID, "", lane, xf, yf, angle, keep_route)
        self._api.vehicle.setSpeed(EGO_ID, speed)

    def move_ego_on_lane(self, edge: str, lane: int, s: float, speed: float, length: float, edge_length: float,
                         dt: float) -> None:
        """Place the ego by lane coordinates (moveTo): ~0.4 us against ~30-100 us for moveToXY (libsumo).

        moveTo acts at once and SUMO then drives the ego speed * dt further within the
        step, so it is placed that much behind; after the step SUMO's ego front is at
        ``s + length / 2`` on its lane centre (no lateral offset); the env's own box test
        still checks the true footprint.
        """
        pos = min(max(s + 0.5 * length - speed * dt, 0.0), edge_length)
        self._api.vehicle.moveTo(EGO_ID, f"{edge}_{lane}", pos)
        self._api.vehicle.setSpeed(EGO_ID, speed)

    def step(self) -> None:
        if self._clock is None:
            self._api.simulationStep()
            return
        t0, n = self._clock  # traci after a city reload: step to an explicit target time
        self._clock = (t0, n + 1)
        self._api.simulationStep(round(t0 + (n + 1) * self.step_length, 6))

    def context(self) -> dict[str, dict[int, Any]]:
        """Vehicles within context_range_m of the ego: id -> {var: value} (the ego included).

        The caller may change the dict until the next step (traci refills its own store then).
        """
        return self._api.vehicle.getContextSubscriptionResults(EGO_ID)

    def all_vehicles(self) -> dict[str, tuple[tuple[float, float], float, float, int, str]]:
        """Every vehicle: id -> (front position, angle deg, speed, lane index, type). Slow path for scenes."""
        v = self._api.vehicle
        return {vid: (v.getPosition(vid), v.getAngle(vid), v.getSpeed(vid), v.getLaneIndex(vid),
                     base_type(v.getTypeID(vid)))
                for vid in v.getIDList()}

    def ego_collision_partners(self) -> list[str]:
        """Ids of vehicles SUMO reports in a collision with the ego this step."""
        out = []
        for c in self._api.simulation.getCollisions():
            if c.collider == EGO_ID:
                out.append(c.victim)
            elif c.victim == EGO_ID:
                out.append(c.collider)
        return out

    def close(self) -> None:
        """End the simulation: libsumo's slot is freed; a traci sim's sumo child has exited on return."""
        global _LIBSUMO_OWNER
        if self.closed:
            return
        self.closed = True
        if self._proc is None:
            try:
                self._api.close()
            finally:
                if _LIBSUMO_OWNER is self:
                    _LIBSUMO_OWNER = None
            return
        try:
            if self._api._socket is not None:  # bound the wait for sumo's reply to close
                self._api._socket.settimeout(TRACI_CLOSE_TIMEOUT_S)
            self._api.close(wait=False)  # the wait for the exit is _stop's
        except Exception as exc:  # noqa: BLE001 - sumo already gone (killed, crashed): nothing left to tell it
            log.warning("closing the TraCI connection to sumo (pid %d) failed: %s", self._proc.pid, exc)
        finally:
            _stop(self._proc)
            if self._stderr is not None:
                self._stderr.close()
