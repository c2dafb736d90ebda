"""Initial placement of the ego and the traffic of a scenario, drawn from a seeded generator."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hiril.env.road import VehicleType
from hiril.env.scenario import Range, ScenarioError, ScenarioSpec

MAX_DRAWS = 200
"""Attempts per randomly placed vehicle before the spec is declared unsatisfiable."""


@dataclass(frozen=True)
class Placement:
    """One vehicle's initial state: route coordinate of its centre, lane and speed."""

    id: str
    type: str
    lane: int
    s: float
    """Centre distance along the route (m)."""
    speed: float
    max_speed: float | None = None
    """IDM desired speed when the spec's max_speed_factor sets one (m/s); None: the vType's."""


def _draw(rng: np.random.Generator, r: Range) -> float:
    return float(r[0]) if r[0] == r[1] else float(rng.uniform(r[0], r[1]))


def _pick(rng: np.random.Generator, types: tuple[tuple[str, float], ...]) -> str:
    """One vType drawn from (vType, weight) pairs, the weights normalised."""
    weights = np.array([w for _, w in types])
    return types[int(rng.choice(len(types), p=weights / weights.sum()))][0]


def _clear(p_lane: int, p_s: float, p_len: float, placed: list[Placement], vtypes: dict[str, VehicleType],
           gap: float) -> bool:
    for q in placed:
        if q.lane == p_lane and abs(q.s - p_s) < 0.5 * (p_len + vtypes[q.type].length) + gap:
            return False
    return True


def sample_placements(spec: ScenarioSpec, vtypes: dict[str, VehicleType], num_lanes: int,
                      rng: np.random.Generator) -> tuple[Placement, list[Placement]]:
    """Ego and traffic placements for one episode.

    Initial speeds are capped at the vType's maxSpeed (and at the drawn desired speed).  Fixed vehicles keep
    their spec position (drawn if given as a range) and draw their vType first when the spec gives a
    mixture; random traffic is rejection-sampled so that vehicles in one lane keep ``min_gap_m`` bumper
    to bumper.
    """
    ego = Placement("ego", "ego", spec.ego.lane, _draw(rng, spec.ego.s), _draw(rng, spec.ego.speed))
    placed: list[Placement] = [ego]
    for i, v in enumerate(spec.traffic):
        vtype = _pick(rng, v.types) if v.types else v.type  # a mixture: drawn first (none: no draw, as before)
        speed = min(_draw(rng, v.speed), vtypes[vtype].max_speed)
        placed.append(Placement(f"{vtype}_{i}", vtype, v.lane, _draw(rng, v.s), speed))
    rnd = spec.random_traffic
    if rnd is not None:
        count = int(rng.integers(rnd.count[0], rnd.count[1] + 1))
        for j in range(count):
            vtype = _pick(rng, rnd.types)
            length = vtypes[vtype].length
            for _ in range(MAX_DRAWS):
                lane = rnd.lanes[int(rng.integers(len(rnd.lanes)))]
                s = _draw(rng, rnd.s)
                if s - 0.5 * length >= 0.0 and _clear(lane, s, length, placed, vtypes, rnd.min_gap_m):
                    break
            else:
                raise ScenarioError(
                    f"{spec.path}: field 'random_traffic' cannot place {count} vehicles with min_gap_m="
                    f"{rnd.min_gap_m} in s={list(rnd.s)}; widen 's' or lower 'count'/'min_gap_m'")
            speed = min(_draw(rng, rnd.speed), vtypes[vtype].max_speed)
            placed.append(Placement(f"{vtype}_r{j}", vtype, lane, s, speed))
    if spec.max_speed_factor is not None:
        # Drawn after every placement, so a spec with the factor places its vehicles exactly as
        # the same spec without it does (same seed): only the drivers' desired speeds differ.
        for i in range(1, len(placed)):
            q = placed[i]
            vmax = vtypes[q.type].max_speed * _draw(rng, spec.max_speed_factor)
            placed[i] = replace(q, max_speed=vmax, speed=min(q.speed, vmax))
    for p in placed:
        if p.lane >= num_lanes:
            raise ScenarioError(f"{spec.path}: vehicle {p.id} has lane {p.lane} but the road has {num_lanes} lanes")
    return ego, placed[1:]
