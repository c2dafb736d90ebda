"""Oriented-box overlap (separating axis theorem), vectorised over the other vehicles.

SUMO misses some collisions of vehicles placed with moveToXY (it checks along lanes),
so the env also tests the ego's box against every nearby vehicle's box each step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hiril.env.observation import Traffic


def box_corners(x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Corners of centre-referenced boxes: inputs (K,) -> (K, 4, 2), counter-clockwise."""
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    fx, fy = c * hl, s * hl  # half-length along heading
    lx, ly = -s * hw, c * hw  # half-width to the left
    corners = np.empty((len(x), 4, 2))
    corners[:, 0, 0], corners[:, 0, 1] = x + fx - lx, y + fy - ly  # front right
    corners[:, 1, 0], corners[:, 1, 1] = x + fx + lx, y + fy + ly  # front left
    corners[:, 2, 0], corners[:, 2, 1] = x - fx + lx, y - fy + ly  # rear left
    corners[:, 3, 0], corners[:, 3, 1] = x - fx - lx, y - fy - ly  # rear right
    return corners


def _axes(corners: np.ndarray) -> np.ndarray:
    """The two edge normals of each box: (K, 4, 2) -> (K, 2, 2) unit axes."""
    e = np.stack([corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 1]], axis=1)  # K x 2 x 2
    return e / np.linalg.norm(e, axis=2, keepdims=True)


def boxes_overlap(ego: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Whether box ``ego`` (4, 2) overlaps each of ``others`` (K, 4, 2) -> bool (K,).

    Two convex boxes are disjoint iff their projections are disjoint on one of the
    four edge normals (two per box).  Touching counts as overlap.
    """
    k = len(others)
    if k == 0:
        return np.zeros(0, dtype=bool)
    ego_b = np.broadcast_to(ego, (k, 4, 2))
    axes = np.concatenate([_axes(ego[None]).repeat(k, axis=0), _axes(others)], axis=1)  # K x 4 x 2
    pa = np.einsum("kac,kpc->kap", axes, ego_b)  # K x 4 axes x 4 corners
    pb = np.einsum("kac,kpc->kap", axes, others)  # K x 4 x 4
    separated = (pa.max(axis=2) < pb.min(axis=2)) | (pb.max(axis=2) < pa.min(axis=2))  # K x 4
    return ~separated.any(axis=1)


def first_overlap(x: float, y: float, heading: float, length: float, width: float, traffic: Traffic) -> int | None:
    """Index in ``traffic`` of the first vehicle whose box overlaps the box (x, y, heading, length,
    width), or None: the env's geometric collision test (DriveEnv), and the intention's predicted
    one (hiril.gate.intention). A cheap exact test on the box's own two axes first (each other box's
    projected half-extents); only the vehicles that pass it get the full separating-axis test."""
    c, s = math.cos(heading), math.sin(heading)
    ehl, ehw = 0.5 * length, 0.5 * width
    near = []
    for k in range(len(traffic)):
        dx, dy = traffic.x[k] - x, traffic.y[k] - y
        dh = traffic.heading[k] - heading
        ac, asn = abs(math.cos(dh)), abs(math.sin(dh))
        hl, hw = 0.5 * traffic.length[k], 0.5 * traffic.width[k]
        if abs(c * dx + s * dy) <= ehl + ac * hl + asn * hw and abs(c * dy - s * dx) <= ehw + asn * hl + ac * hw:
            near.append(k)
    if not near:
        return None
    box = box_corners(np.array([x]), np.array([y]), np.array([heading]), np.array([length]), np.array([width]))[0]
    idx = np.array(near)
    arr = traffic.arrays()
    boxes = box_corners(arr.x[idx], arr.y[idx], arr.heading[idx], arr.length[idx], arr.width[idx])
    hit = idx[boxes_overlap(box, boxes)]
    return int(hit[0]) if len(hit) else None
