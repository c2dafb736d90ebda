"""The privileged scene: everything a scripted driver or a console needs, as plain data.

``DriveEnv.scene()`` returns a :class:`Scene`.  All leaves are Python floats, ints,
strings, bools or lists of them, so ``scene.to_dict()`` goes straight into JSON or
MessagePack and ``Scene.from_dict`` rebuilds it.  Units: metres, seconds, m/s,
radians (heading counter-clockwise from world +x); x/y are the vehicle *centre*.
``s`` is the distance along the route from its start, ``d`` the lateral offset from
the road centre line (positive left); lane index 0 is the rightmost lane.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from functools import cached_property
from typing import Any


@dataclass(frozen=True)
class EgoState:
    """The ego vehicle."""

    x: float
    y: float
    heading: float
    """rad, counter-clockwise from +x."""
    speed: float
    """m/s, >= 0."""
    length: float
    width: float
    lateral_offset: float
    """Offset of the centre from its lane's centre line (m, positive left)."""
    lane_index: int
    """Lane containing the centre (0 = rightmost)."""
    distance_along_route: float
    """s of the centre (m)."""
    steer: float
    """Front-wheel steering angle applied last step (rad, positive left)."""
    d: float = 0.0
    """Lateral offset from the road centre line (m)."""
    heading_error: float = 0.0
    """heading minus the road tangent heading at s, wrapped to [-pi, pi] (rad)."""


@dataclass(frozen=True)
class VehicleState:
    """Another vehicle (SUMO-driven, IDM)."""

    id: str
    x: float
    y: float
    heading: float
    speed: float
    length: float
    width: float
    lane_index: int
    vclass: str
    """SUMO vehicle class: passenger, truck, bus, motorcycle."""
    s: float = 0.0
    """Distance along the route of the centre (m)."""
    d: float = 0.0
    """Lateral offset from the road centre line (m)."""


@dataclass(frozen=True)
class RoadInfo:
    """Static road geometry for driving and drawing (polylines are [[x, y], ...])."""

    num_lanes: int
    lane_width: float
    """m (all lanes)."""
    lane_widths: list[float]
    lane_centres: list[list[list[float]]]
    """Per lane index (0 = rightmost), its centre polyline."""
    lane_offsets: list[float]
    """Per lane index, the lateral offset d of its centre (m)."""
    left_edge: list[list[float]]
    right_edge: list[list[float]]
    centre: list[list[float]]
    """Road centre line, sampled every ``centre_spacing`` metres of s."""
    centre_spacing: float
    """s spacing of ``centre`` points (m): point i is at s = i * centre_spacing."""
    goal_line: list[list[float]]
    """Two points: the goal line's right and left ends."""
    goal_s: float
    """Distance along the route of the goal line (m)."""
    start_s: float
    """Distance along the route where the ego started this episode (m)."""

    @cached_property
    def _as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict, built once per RoadInfo and shared by every Scene.to_dict() of the
        episode (the road is static): treat it as read-only."""
        return self._as_dict


@dataclass(frozen=True)
class Scene:
    """A snapshot of the episode after the last step (or reset)."""

    t: float
    """Episode time (s)."""
    step: int
    scenario: str
    ego: EgoState
    others: list[VehicleState]
    """Every other vehicle in the simulation, nearest first."""
    road: RoadInfo
    goal_distance: float
    """Remaining distance along the route from the ego's centre to the goal line (m)."""
    distance_travelled: float
    """Ego progress along the route since reset (m)."""
    dt: float = 0.1
    """Step length (s)."""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (nested dicts/lists of floats, ints, strs, bools); the "road" entry is
        shared between the scenes of one episode (see RoadInfo.to_dict), treat it as read-only."""
        return {
            "t": self.t, "step": self.step, "scenario": self.scenario, "ego": dict(vars(self.ego)),
            "others": [dict(vars(o)) for o in self.others], "road": self.road.to_dict(),
            "goal_distance": self.goal_distance, "distance_travelled": self.distance_travelled, "dt": self.dt,
            "extra": dict(self.extra),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scene:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(
                t=float(d["t"]), step=int(d["step"]), scenario=str(d["scenario"]),
                ego=EgoState(**d["ego"]), others=[VehicleState(**o) for o in d["others"]],
                road=RoadInfo(**{f.name: d["road"][f.name] for f in fields(RoadInfo)}),
                goal_distance=float(d["goal_distance"]),
                distance_travelled=float(d["distance_travelled"]), dt=float(d.get("dt", 0.1)),
                extra=dict(d.get("extra", {})),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"not a Scene dict: {exc}") from None
