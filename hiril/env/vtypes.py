"""The traffic's vehicle types as SUMO drives them: size and IDM car following.

Read from the ``vtypes.add.xml`` the bundled scenarios give SUMO (the one source: what SUMO is
told), for whoever predicts the traffic outside SUMO: the look-ahead's IDM traffic
(hiril.gate.intention, ``--lookahead-traffic idm``). :func:`nearest_type` names the type of a
vehicle the observation shows by its size, the only thing the observation says of its type.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from hiril.env.scenario import BUNDLED_SCENARIO_DIR, VEHICLE_TYPES

__all__ = ["CarFollowing", "traffic_vtypes", "nearest_type", "VTYPES_FILE"]

VTYPES_FILE = BUNDLED_SCENARIO_DIR / "vtypes.add.xml"


@dataclass(frozen=True)
class CarFollowing:
    """One vType's size and IDM parameters (SUMO's attribute names in brackets; SI units)."""

    vtype: str
    length: float  # [length] m
    width: float  # [width] m
    min_gap: float  # [minGap] m: IDM's s0, bumper to bumper at a standstill
    max_speed: float  # [maxSpeed] m/s: IDM's desired speed v0 where the spec sets no max_speed_factor
    accel: float  # [accel] m/s^2: IDM's a
    decel: float  # [decel] m/s^2: IDM's comfortable b
    emergency_decel: float  # [emergencyDecel] m/s^2: the hardest braking SUMO applies
    tau: float  # [tau] s: IDM's time headway T
    delta: float  # [delta]: IDM's acceleration exponent


_ATTRS = {"length": "length", "width": "width", "min_gap": "minGap", "max_speed": "maxSpeed", "accel": "accel",
          "decel": "decel", "emergency_decel": "emergencyDecel", "tau": "tau", "delta": "delta"}


@functools.cache
def traffic_vtypes(path: Path = VTYPES_FILE) -> dict[str, CarFollowing]:
    """The traffic's vTypes (:data:`hiril.env.scenario.VEHICLE_TYPES`) in ``path``, by id. ValueError,
    naming the file, the vType and the attribute, where one is missing, not a number or not > 0."""
    root = ET.parse(path).getroot()
    found = {el.get("id"): el for el in root.iter("vType")}
    out = {}
    for name in VEHICLE_TYPES:
        el = found.get(name)
        if el is None:
            raise ValueError(f"{path}: no vType {name!r} (the traffic's types are {', '.join(VEHICLE_TYPES)})")
        if el.get("carFollowModel", "Krauss") != "IDM":
            raise ValueError(f"{path}: vType {name!r} is driven by {el.get('carFollowModel', 'Krauss')!r}, not IDM")
        vals: dict[str, float] = {}
        for field, attr in _ATTRS.items():
            raw = el.get(attr)
            try:
                v = float(raw) if raw is not None else math.nan
            except ValueError:
                v = math.nan
            if not v > 0:
                raise ValueError(f"{path}: vType {name!r} needs {attr} > 0 for IDM car following, got {raw!r}")
            vals[field] = v
        out[name] = CarFollowing(vtype=name, **vals)
    return out


def nearest_type(length: float, width: float, types: dict[str, CarFollowing] | None = None) -> CarFollowing:
    """The vType whose size is nearest to ``length`` x ``width`` (m): the observation gives a
    vehicle's size, not its type, and the traffic's four types differ in length by 2.4 m or more."""
    cands = (types or traffic_vtypes()).values()
    return min(cands, key=lambda c: (c.length - length) ** 2 + (c.width - width) ** 2)
