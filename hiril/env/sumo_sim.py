"""The libsumo simulation behind one DriveEnv: start, fast reset, ego placement, context reads.

libsumo holds one simulation per process, so at most one :class:`SumoSim` may be live;
a second raises RuntimeError.  Reset does not reload SUMO: it removes every vehicle
and re-adds the episode's ones (inserted at rest, then given their speed with
setPreviousSpeed, so insertion never fails on speed), several times faster than
simulation.loadState or simulation.load (bench/env.py, docs/benchmarks.md).  SUMO itself is
deterministic here (vTypes have speedDev 0, IDM has no noise), so an episode depends
only on the placements, which the env draws from its seeded generator.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from hiril.env.scenario import ScenarioSpec
from hiril.env.traffic import Placement

log = logging.getLogger(__name__)

EGO_ID = "ego"
_LIVE: SumoSim | None = None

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


class SumoSim:
    """A live libsumo simulation; use :meth:`close` (or the owning env's close) to free the slot."""

    def __init__(self, spec: ScenarioSpec, step_length: float, context_range_m: float) -> None:
        global _LIVE
        if _LIVE is not None:
            raise RuntimeError(
                "a DriveEnv (libsumo simulation) is already live in this process; libsumo runs one "
                "simulation per process. Close the other env first, or run several envs in separate "
                "processes: gymnasium.vector.AsyncVectorEnv([...], context='spawn')")
        import libsumo  # first env construction is where libsumo gets imported

        self._ls: Any = libsumo
        self.spec = spec
        self.context_range_m = context_range_m
        libsumo.start(sumo_command(spec, step_length))
        _LIVE = self
        self.closed = False
        log.debug("libsumo started for scenario %s", spec.name)

    def reset(self, ego: Placement, ego_length: float, others: list[Placement], lengths: dict[str, float]) -> None:
        """Replace all vehicles by the episode's placements (inserted after one SUMO step)."""
        ls = self._ls
        for vid in ls.vehicle.getIDList():
            ls.vehicle.remove(vid)
        for vid in ls.simulation.getPendingVehicles():
            ls.vehicle.remove(vid)
        for p in [ego, *others]:
            length = ego_length if p is ego else lengths[p.type]
            ls.vehicle.add(p.id, self.spec.route, p.type, depart="now", departLane=str(p.lane),
                           departPos=f"{p.s + 0.5 * length:.3f}", departSpeed="0")
        ls.simulationStep()
        present = set(ls.vehicle.getIDList())
        missing = [p.id for p in [ego, *others] if p.id not in present]
        if missing:
            raise RuntimeError(f"{self.spec.path}: SUMO refused to insert {missing} (overlap or unsafe gap); "
                               "space the traffic further apart in the spec")
        for p in others:
            if p.max_speed is not None:
                ls.vehicle.setMaxSpeed(p.id, p.max_speed)  # this driver's IDM desired speed
        for p in [ego, *others]:
            # Inserted at rest (always accepted when not overlapping), then given its initial speed
            # as if it had driven it last step, so IDM continues from there.
            ls.vehicle.setPreviousSpeed(p.id, p.speed)
        for p in others:
            ls.vehicle.setLaneChangeMode(p.id, 0)  # traffic keeps its lane; car following is IDM
        ls.vehicle.setSpeedMode(EGO_ID, 32)
        ls.vehicle.setLaneChangeMode(EGO_ID, 0)
        ls.vehicle.subscribeContext(EGO_ID, CMD_GET_VEHICLE_VARIABLE, self.context_range_m, CONTEXT_VARS)

    def move_ego(self, x: float, y: float, heading: float, speed: float, length: float, lane: int) -> None:
        """Place the ego (centre x, y, heading rad) with moveToXY(keepRoute=2); SUMO uses the front bumper."""
        xf = x + 0.5 * length * math.cos(heading)
        yf = y + 0.5 * length * math.sin(heading)
        angle = 90.0 - math.degrees(heading)
        self._ls.vehicle.moveToXY(EGO_ID, "", lane, xf, yf, angle, 2)
        self._ls.vehicle.setSpeed(EGO_ID, speed)

    def move_ego_on_lane(self, edge: str, lane: int, s: float, speed: float, length: float, edge_length: float,
                         dt: float) -> None:
        """Place the ego by lane coordinates (moveTo): ~0.4 us against ~30-100 us for moveToXY.

        moveTo acts at once and SUMO then drives the ego speed * dt further within the
        step, so it is placed that much behind; after the step SUMO's ego front is at
        ``s + length / 2`` on its lane centre (no lateral offset); the env's own box test
        still checks the true footprint.
        """
        pos = min(max(s + 0.5 * length - speed * dt, 0.0), edge_length)
        self._ls.vehicle.moveTo(EGO_ID, f"{edge}_{lane}", pos)
        self._ls.vehicle.setSpeed(EGO_ID, speed)

    def step(self) -> None:
        self._ls.simulationStep()

    def context(self) -> dict[str, dict[int, Any]]:
        """Vehicles within context_range_m of the ego: id -> {var: value} (the ego included)."""
        return self._ls.vehicle.getContextSubscriptionResults(EGO_ID)

    def all_vehicles(self) -> dict[str, tuple[tuple[float, float], float, float, int, str]]:
        """Every vehicle: id -> (front position, angle deg, speed, lane index, type). Slow path for scenes."""
        v = self._ls.vehicle
        return {vid: (v.getPosition(vid), v.getAngle(vid), v.getSpeed(vid), v.getLaneIndex(vid),
                     base_type(v.getTypeID(vid)))
                for vid in v.getIDList()}

    def ego_collision_partners(self) -> list[str]:
        """Ids of vehicles SUMO reports in a collision with the ego this step."""
        out = []
        for c in self._ls.simulation.getCollisions():
            if c.collider == EGO_ID:
                out.append(c.victim)
            elif c.victim == EGO_ID:
                out.append(c.collider)
        return out

    def close(self) -> None:
        global _LIVE
        if self.closed:
            return
        self.closed = True
        try:
            self._ls.close()
        finally:
            if _LIVE is self:
                _LIVE = None
