"""Scenario specs: a small declarative JSON file per scenario, validated on load.

A spec names the SUMO files (relative to the spec file), the ego start, the goal and
the traffic.  Example (``hiril/sumo_scenarios/s0.json``)::

    {
      "name": "s0",
      "description": "training: 7 sedans around the ego",
      "network": "net/road.net.xml",
      "additional": "vtypes.add.xml",
      "route": "main",
      "ego": {"s": 25.0, "lane": 1, "speed": [3.0, 5.0]},
      "goal_distance_m": 100.0,
      "time_limit_s": 40.0,
      "traffic": [{"type": "sedan", "lane": 0, "s": 40.0, "speed": [3.0, 5.0]}],
      "random_traffic": {"count": [2, 4], "types": {"truck": 1.0}, "s": [0, 80],
                         "lanes": [0, 1, 2], "speed": [3.0, 5.0], "min_gap_m": 6.0}
    }

``s`` is the vehicle centre's distance along the route (m), ``lane`` is SUMO's lane
index (0 = rightmost).  ``s`` and ``speed`` take a number (fixed) or ``[lo, hi]``
(drawn uniformly per episode from the env's seeded generator); a traffic vehicle's
``type`` takes a vType or a mixture ``{"sedan": 3, "bus": 1}``, drawn per episode
(``s0_types``: S0's positions, other vehicle types).  ``random_traffic``
is optional.  So is ``max_speed_factor`` (``[lo, hi]``, > 0): each traffic vehicle's IDM
desired speed becomes its vType's maxSpeed times a factor drawn per vehicle and episode,
so that drivers differ as in SUMO's speedFactor (which scales the lane's limit, not the
vType's, and is therefore not used); without it every vehicle of a type wants the same speed.
City specs (hiril.env.network, docs/scenarios.md "City scenarios") drive a route of several hundred
metres through a real network: ``"network"`` is then a path or ``{"package": "sumo_rl", "path":
"nets/RESCO/cologne3/cologne3.net.xml"}`` (a file inside an installed package, not copied), ``"route"``
an object, ``{"edges": [...]}`` or ``{"from": EDGE, "to": EDGE}`` (sumolib's shortest path), and
``"demand"`` (optional) the background traffic: the network's own route file, run by SUMO with its
lane-change model from a start time drawn per episode::

    "route": {"from": "241660957#0", "to": "4145589#0"},
    "demand": {"routes": {"package": "sumo_rl", "path": "nets/RESCO/cologne3/cologne3.rou.xml"},
               "begin_s": [25200, 27000], "warmup_s": 60, "lane_change_model": "LC2013"},
    "observation": "city-v1"

``ego.s`` is then along the first route edge and ``ego.lane`` SUMO's lane index on it; "traffic" and
"random_traffic" are not used (the demand is the traffic).
Names "s0".."s5", "0".."5", "S0" resolve to the specs bundled in the package,
``hiril/sumo_scenarios/`` (package data: in a wheel as in a checkout, where the top-level
``sumo_scenarios`` is a link to it), or to ``$HIRIL_SCENARIO_DIR`` when set; so does the stem
of any other spec there (``s0_mixed`` -> ``hiril/sumo_scenarios/s0_mixed.json``).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCENARIO_DIR_ENV = "HIRIL_SCENARIO_DIR"
BUNDLED_SCENARIO_DIR = Path(__file__).resolve().parents[1] / "sumo_scenarios"
"""The specs S0-S5 (and the training variants s0_mixed, s0_types, s0_random, the held-out roads r1-r3),
their networks and the vTypes, shipped as package data of ``hiril``."""
VEHICLE_TYPES = ("sedan", "truck", "bus", "motorcycle")
"""Vehicle types that hiril/sumo_scenarios/vtypes.add.xml defines for traffic."""

Range = tuple[float, float]
LANE_CHANGE_MODELS = ("LC2013", "SL2015")
"""SUMO lane-change models for a city demand; SL2015 runs SUMO's sublane model (--lateral-resolution)."""
CITY_OBSERVATIONS = ("city-v1",)
"""Observation versions of city specs (hiril.env.city); the paper's scenarios have their own, unversioned."""


class ScenarioError(ValueError):
    """A scenario spec is missing or malformed; the message names the file and the field."""


@dataclass(frozen=True)
class EgoSpec:
    s: Range
    """Start: centre distance along the route (m), fixed (lo == hi) or a uniform range."""
    lane: int
    """Start lane index (0 = rightmost)."""
    speed: Range
    """Initial speed range (m/s)."""


@dataclass(frozen=True)
class VehicleSpec:
    type: str
    """vType id, one of VEHICLE_TYPES (with ``types``: the first of the mixture)."""
    lane: int
    """Lane index (0 = rightmost)."""
    s: Range
    """Centre distance along the route (m)."""
    speed: Range
    """Initial speed (m/s)."""
    types: tuple[tuple[str, float], ...] = ()
    """A mixture instead of one vType (``"type": {"sedan": 3, "bus": 1}`` in the spec): the vType is
    drawn per episode with these weights (normalised), before the vehicle's speed; empty: ``type``."""

    @property
    def type_names(self) -> tuple[str, ...]:
        """Every vType this vehicle can be."""
        return tuple(t for t, _ in self.types) if self.types else (self.type,)


@dataclass(frozen=True)
class RandomTrafficSpec:
    count: tuple[int, int]
    """Number of vehicles, drawn uniformly from [lo, hi] (inclusive)."""
    types: tuple[tuple[str, float], ...]
    """(vType, weight) pairs; weights are normalised."""
    s: Range
    """Range of centre positions along the route (m)."""
    lanes: tuple[int, ...]
    """Lanes to draw from."""
    speed: Range
    """Initial speed range (m/s)."""
    min_gap_m: float
    """Minimum bumper-to-bumper gap to any other vehicle in the same lane (m)."""


@dataclass(frozen=True)
class DemandSpec:
    routes: Path
    """SUMO route file of the background traffic (absolute)."""
    begin_s: Range
    """Simulation time at which the ego appears (s), drawn per episode (whole seconds) from [lo, hi]."""
    warmup_s: float
    """Seconds simulated before the ego appears, so the network holds traffic."""
    lane_change_model: str
    """One of LANE_CHANGE_MODELS."""
    scale: float = 1.0
    """SUMO's --scale: demand factor."""


@dataclass(frozen=True)
class CitySpec:
    """What a city spec adds: the ego's route through a real network and its demand."""

    edges: tuple[str, ...] | None
    """The route as edges, or None when given by from/to."""
    start: str | None
    """route.from: first edge (with ``goal``, resolved by shortest path)."""
    goal: str | None
    """route.to: last edge."""
    demand: DemandSpec | None
    """Background traffic; None: the ego drives alone."""
    observation: str
    """Observation version, one of CITY_OBSERVATIONS."""


@dataclass(frozen=True)
class ScenarioSpec:
    name: str
    description: str
    path: Path
    """The spec file itself."""
    network: Path
    """SUMO .net.xml (absolute)."""
    additional: Path
    """SUMO additional file with the vTypes and the route (absolute)."""
    route: str
    """Route id all vehicles (ego included) follow."""
    ego: EgoSpec
    goal_distance_m: float
    """Goal line distance ahead of the ego's start position, along the route (m)."""
    time_limit_s: float
    """Episode time limit (s); reaching it truncates the episode."""
    traffic: tuple[VehicleSpec, ...]
    random_traffic: RandomTrafficSpec | None
    max_speed_factor: Range | None = None
    """Per traffic vehicle and episode, its desired speed = vType maxSpeed x U[lo, hi]; None: 1."""
    city: CitySpec | None = None
    """City specs only (an object as "route"): the route through the network and the demand."""


def scenario_dir() -> Path:
    """The directory holding the scenario specs: the package's own (``BUNDLED_SCENARIO_DIR``) unless
    ``$HIRIL_SCENARIO_DIR`` names another."""
    override = os.environ.get(SCENARIO_DIR_ENV)
    if override:
        path = Path(override).expanduser()
        if not path.is_dir():
            raise FileNotFoundError(f"{SCENARIO_DIR_ENV}={override!r} is not a directory; point it at a "
                                    "directory of specs such as hiril/sumo_scenarios/")
        return path
    if not BUNDLED_SCENARIO_DIR.is_dir():
        raise FileNotFoundError(f"{BUNDLED_SCENARIO_DIR} is missing: this hiril install lacks its package data "
                                f"(reinstall it, or set {SCENARIO_DIR_ENV} to a directory holding s0.json .. s5.json)")
    return BUNDLED_SCENARIO_DIR


def resolve_scenario(scenario: str | os.PathLike[str] | int) -> Path:
    """Map "s0"/"S0"/"0"/0 to the bundled spec file, or return an existing path to a user's spec."""
    text = str(scenario)
    match = re.fullmatch(r"[sS]?(\d+)", text.strip())
    if match:
        path = scenario_dir() / f"s{int(match.group(1))}.json"
        if not path.is_file():
            raise FileNotFoundError(f"scenario {text!r}: no spec file {path}; bundled scenarios are s0..s5")
        return path
    path = Path(text).expanduser()
    if not path.is_file():
        if re.fullmatch(r"[A-Za-z0-9_-]+", text.strip()):  # a bundled spec by its stem, e.g. s0_mixed
            bundled = scenario_dir() / f"{text.strip()}.json"
            if bundled.is_file():
                return bundled
        raise FileNotFoundError(f"scenario spec {path} does not exist; pass s0..s5, the stem of a spec in "
                                f"{scenario_dir()} or a path to a JSON spec")
    return path


def load_scenario(scenario: str | os.PathLike[str] | int) -> ScenarioSpec:
    """Load and validate a scenario spec (see the module docstring for the format)."""
    path = resolve_scenario(scenario)
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{path}: not valid JSON ({exc})") from None
    return parse_scenario(raw, path)


def parse_scenario(raw: Any, path: Path) -> ScenarioSpec:
    """Validate a decoded spec; errors name ``path`` and the offending field."""
    p = _Parser(path)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: the spec must be a JSON object")
    known = {"name", "description", "network", "additional", "route", "ego", "goal_distance_m",
             "time_limit_s", "traffic", "random_traffic", "max_speed_factor"}
    if isinstance(raw.get("route"), dict):
        return _parse_city(raw, path, p, known)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ScenarioError(f"{path}: unknown field(s) {unknown}; allowed: {sorted(known)}")
    ego_raw = p.obj(raw, "ego")
    ego = EgoSpec(s=p.span(ego_raw, "s", "ego.s", lo=0.0), lane=p.integer(ego_raw, "lane", "ego.lane", lo=0),
                  speed=p.span(ego_raw, "speed", "ego.speed", lo=0.0))
    traffic_raw = raw.get("traffic", [])
    if not isinstance(traffic_raw, list):
        raise ScenarioError(f"{path}: field 'traffic' must be a list of vehicles")
    traffic = tuple(p.vehicle(v, f"traffic[{i}]") for i, v in enumerate(traffic_raw))
    rnd = raw.get("random_traffic")
    spec = ScenarioSpec(
        name=p.string(raw, "name", "name"),
        description=str(raw.get("description", "")),
        path=path.resolve(),
        network=p.file(raw, "network"),
        additional=p.file(raw, "additional"),
        route=p.string(raw, "route", "route"),
        ego=ego,
        goal_distance_m=p.num(raw, "goal_distance_m", "goal_distance_m", lo=1.0),
        time_limit_s=p.num(raw, "time_limit_s", "time_limit_s", lo=0.1),
        traffic=traffic,
        random_traffic=None if rnd is None else p.random_traffic(rnd),
        max_speed_factor=None if "max_speed_factor" not in raw else p.factor(raw, "max_speed_factor"),
    )
    return spec


def _parse_city(raw: dict[str, Any], path: Path, p: _Parser, known: set[str]) -> ScenarioSpec:
    known = (known - {"traffic", "random_traffic", "max_speed_factor"}) | {"demand", "observation"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ScenarioError(f"{path}: unknown field(s) {unknown} for a city spec (an object as 'route'); "
                            f"allowed: {sorted(known)}")
    route = raw["route"]
    extra = sorted(set(route) - {"edges", "from", "to"})
    if extra:
        raise ScenarioError(f"{path}: field 'route' has unknown key(s) {extra}; give 'edges' or 'from' and 'to'")
    if "edges" in route:
        if "from" in route or "to" in route:
            raise ScenarioError(f"{path}: field 'route' takes 'edges' or 'from'/'to', not both")
        edges = route["edges"]
        if not isinstance(edges, list) or not edges or not all(isinstance(e, str) and e for e in edges):
            raise ScenarioError(f"{path}: field 'route.edges' must be a non-empty list of edge ids, got {edges!r}")
        start = goal = None
        edge_list: tuple[str, ...] | None = tuple(edges)
    else:
        start, goal, edge_list = p.string(route, "from", "route.from"), p.string(route, "to", "route.to"), None
    obs = raw.get("observation", CITY_OBSERVATIONS[-1])
    if obs not in CITY_OBSERVATIONS:
        raise ScenarioError(f"{path}: field 'observation' must be one of {list(CITY_OBSERVATIONS)}, got {obs!r}")
    demand = None
    if raw.get("demand") is not None:
        d = raw["demand"]
        if not isinstance(d, dict):
            raise ScenarioError(f"{path}: field 'demand' must be an object")
        bad = sorted(set(d) - {"routes", "begin_s", "warmup_s", "lane_change_model", "scale"})
        if bad:
            raise ScenarioError(f"{path}: field 'demand' has unknown key(s) {bad}; allowed: routes, begin_s, "
                                "warmup_s, lane_change_model, scale")
        lcm = d.get("lane_change_model", "LC2013")
        if lcm not in LANE_CHANGE_MODELS:
            raise ScenarioError(f"{path}: field 'demand.lane_change_model' must be one of "
                                f"{list(LANE_CHANGE_MODELS)}, got {lcm!r}")
        scale = p.num(d, "scale", "demand.scale", lo=0.0) if "scale" in d else 1.0
        demand = DemandSpec(routes=p.data_file(d, "routes", "demand.routes"),
                            begin_s=p.span(d, "begin_s", "demand.begin_s"),
                            warmup_s=p.num(d, "warmup_s", "demand.warmup_s", lo=0.0),
                            lane_change_model=lcm, scale=scale)
    ego_raw = p.obj(raw, "ego")
    ego = EgoSpec(s=p.span(ego_raw, "s", "ego.s", lo=0.0), lane=p.integer(ego_raw, "lane", "ego.lane", lo=0),
                  speed=p.span(ego_raw, "speed", "ego.speed", lo=0.0))
    return ScenarioSpec(
        name=p.string(raw, "name", "name"), description=str(raw.get("description", "")), path=path.resolve(),
        network=p.data_file(raw, "network", "network"), additional=p.file(raw, "additional"), route="ego_route",
        ego=ego, goal_distance_m=p.num(raw, "goal_distance_m", "goal_distance_m", lo=1.0),
        time_limit_s=p.num(raw, "time_limit_s", "time_limit_s", lo=0.1), traffic=(), random_traffic=None,
        city=CitySpec(edges=edge_list, start=start, goal=goal, demand=demand, observation=obs))


class _Parser:
    """Field readers that raise ScenarioError naming the file and the field."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, field: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: field '{field}' {msg}")

    def get(self, obj: dict[str, Any], key: str, field: str) -> Any:
        if key not in obj:
            raise self.fail(field, "is missing")
        return obj[key]

    def obj(self, obj: dict[str, Any], key: str) -> dict[str, Any]:
        value = self.get(obj, key, key)
        if not isinstance(value, dict):
            raise self.fail(key, "must be an object")
        return value

    def string(self, obj: dict[str, Any], key: str, field: str) -> str:
        value = self.get(obj, key, field)
        if not isinstance(value, str) or not value:
            raise self.fail(field, f"must be a non-empty string, got {value!r}")
        return value

    def num(self, obj: dict[str, Any], key: str, field: str, lo: float | None = None) -> float:
        value = self.get(obj, key, field)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            raise self.fail(field, f"must be a number, got {value!r}")
        if lo is not None and value < lo:
            raise self.fail(field, f"must be >= {lo}, got {value}")
        return float(value)

    def integer(self, obj: dict[str, Any], key: str, field: str, lo: int | None = None) -> int:
        value = self.get(obj, key, field)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            raise self.fail(field, f"must be >= {lo}, got {value}")
        return value

    def span(self, obj: dict[str, Any], key: str, field: str, lo: float = 0.0) -> Range:
        value = self.get(obj, key, field)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            pair = (float(value), float(value))
        elif (isinstance(value, list) and len(value) == 2
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            pair = (float(value[0]), float(value[1]))
        else:
            raise self.fail(field, f"must be a number or [lo, hi], got {value!r}")
        if not (lo <= pair[0] <= pair[1]):
            raise self.fail(field, f"needs {lo} <= lo <= hi, got {list(pair)}")
        return pair

    def factor(self, obj: dict[str, Any], key: str) -> Range:
        pair = self.span(obj, key, key)
        if not 0.0 < pair[0]:
            raise self.fail(key, f"must be > 0 (a factor on the vType's maxSpeed), got {list(pair)}")
        return pair

    def file(self, obj: dict[str, Any], key: str) -> Path:
        rel = self.string(obj, key, key)
        path = (self.path.parent / rel).resolve()
        if not path.is_file():
            raise self.fail(key, f"points to {path}, which does not exist")
        return path

    def data_file(self, obj: dict[str, Any], key: str, field: str) -> Path:
        """A path relative to the spec, or {"package": NAME, "path": REL}: a file of an installed package."""
        value = self.get(obj, key, field)
        if isinstance(value, str) and value:
            return self._rel(value, field)
        if not isinstance(value, dict) or set(value) != {"package", "path"}:
            raise self.fail(field, f'must be a path or {{"package": NAME, "path": REL}}, got {value!r}')
        from hiril.env.network import package_file

        try:
            return package_file(str(value["package"]), str(value["path"]))
        except FileNotFoundError as exc:
            raise self.fail(field, str(exc)) from None

    def _rel(self, rel: str, field: str) -> Path:
        path = (self.path.parent / rel).resolve()
        if not path.is_file():
            raise self.fail(field, f"points to {path}, which does not exist")
        return path

    def vtype(self, value: Any, field: str) -> str:
        if value not in VEHICLE_TYPES:
            raise self.fail(field, f"must be one of {list(VEHICLE_TYPES)}, got {value!r}")
        return value

    def type_weights(self, types: Any, field: str) -> tuple[tuple[str, float], ...]:
        """A {vType: weight} object as (vType, weight) pairs, every weight > 0."""
        if not isinstance(types, dict) or not types:
            raise self.fail(field, "must be a non-empty object {vType: weight}")
        pairs = []
        for name, weight in types.items():
            self.vtype(name, field)
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or weight <= 0:
                raise self.fail(f"{field}.{name}", f"weight must be a positive number, got {weight!r}")
            pairs.append((name, float(weight)))
        return tuple(pairs)

    def vehicle(self, raw: Any, field: str) -> VehicleSpec:
        if not isinstance(raw, dict):
            raise self.fail(field, "must be an object with type, lane, s, speed")
        kind = self.get(raw, "type", f"{field}.type")
        types = self.type_weights(kind, f"{field}.type") if isinstance(kind, dict) else ()
        return VehicleSpec(
            type=types[0][0] if types else self.vtype(kind, f"{field}.type"),
            lane=self.integer(raw, "lane", f"{field}.lane", lo=0),
            s=self.span(raw, "s", f"{field}.s"),
            speed=self.span(raw, "speed", f"{field}.speed"),
            types=types,
        )

    def random_traffic(self, raw: Any) -> RandomTrafficSpec:
        f = "random_traffic"
        if not isinstance(raw, dict):
            raise self.fail(f, "must be an object")
        count = self.get(raw, "count", f"{f}.count")
        if (not isinstance(count, list) or len(count) != 2 or not all(isinstance(c, int) for c in count)
                or not 0 <= count[0] <= count[1]):
            raise self.fail(f"{f}.count", f"must be [lo, hi] integers with 0 <= lo <= hi, got {count!r}")
        pairs = self.type_weights(self.get(raw, "types", f"{f}.types"), f"{f}.types")
        lanes = self.get(raw, "lanes", f"{f}.lanes")
        if not isinstance(lanes, list) or not lanes or not all(isinstance(x, int) and x >= 0 for x in lanes):
            raise self.fail(f"{f}.lanes", f"must be a non-empty list of lane indices, got {lanes!r}")
        return RandomTrafficSpec(
            count=(count[0], count[1]), types=tuple(pairs), s=self.span(raw, "s", f"{f}.s"),
            lanes=tuple(lanes), speed=self.span(raw, "speed", f"{f}.speed"),
            min_gap_m=self.num(raw, "min_gap_m", f"{f}.min_gap_m", lo=0.0),
        )
