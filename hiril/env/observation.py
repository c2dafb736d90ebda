"""Observations: "kinematic" (flat, ego-relative, normalised) and "bev" (top-down raster).

Kinematic vector (float32, length 12 + 9 K, values clipped to [-5, 5]):

    [0]  v / max_speed                [1]  steer / max_steer
    [2]  lane-centre offset / (w_l/2)  [3]  road-centre offset d / half road width
    [4]  heading error / 0.5 rad      [5]  remaining goal distance / goal distance
    [6:9] road heading at s + 5, 15, 30 m minus ego heading (rad / 0.5)
    [9]  distance of the ego centre to the left road edge / half road width
    [10] same for the right edge      [11] last accel command
    then K blocks (by ``slots``, below; zeros when absent) of
    [present, gx/30, gy/30, dvx/10, dvy/10, cos dpsi, sin dpsi, length/10, width/3]
    in the ego frame (x forward, y left). (gx, gy) is the bumper-to-bumper gap: the centre
    offset (dx, dy) shortened by half of both bodies' lengths (widths), keeping its sign, 0
    where the bodies overlap along that axis; "nearest" is the smallest gap. With
    ``gaps=False`` (EnvConfig.obs_gaps) they are the centre offsets (dx, dy) themselves, the
    observation of the earliest runs: a bus's centre 12 m ahead leaves 3.75 m to its
    rear bumper, a sedan's 7.5 m, which centre offsets hide from a policy trained on sedans.
    With ``slots="lanes"`` (EnvConfig.obs_slots, the env's default; K = 6) each block is a
    role, not a rank: the nearest vehicle ahead in the ego's lane, behind it, ahead and behind
    in the lane to the left, ahead and behind in the lane to the right (ahead: centre in front
    of the ego's centre), zeros where no vehicle has the role; vehicles two lanes away are left
    out. Ranked by distance, the same leader sits in block 2-3 on S0 (its side lanes are full)
    and mostly in block 0-1 on S3, so what a policy learned about its leader on S0 was read
    off the wrong block there (docs/hiril.md).

BEV (float32, (4, H, W), ego-centred, heading up, the ego at row ``ego_row``):
channel 0 drivable road, 1 lane lines and road edges, 2 drivable area beyond the
goal line, 3 vehicles (ego included) filled with 0.25 + 0.75 * speed / max_speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import copysign

import numpy as np

from hiril.env.raster import RoadRaster
from hiril.env.road import Road

EGO_FEATURES = 12
VEHICLE_FEATURES = 9
OBS_CLIP = 5.0
BEV_CHANNELS = 4
_clip = np._core.umath.clip  # the ufunc: np.clip's Python wrapper costs ~5 us per call here


class Traffic:
    """The other vehicles near the ego this step (centres, world frame, SI units).

    Per-vehicle values are Python lists (the kinematic path loops over a handful of
    vehicles, which is faster than numpy at that size); :meth:`arrays` gives cached
    numpy copies for the vectorised users (BEV, scene projection).
    """

    __slots__ = ("ids", "x", "y", "heading", "speed", "length", "width", "lane", "vclass", "_arrays")

    def __init__(self, ids: list[str], x: list[float], y: list[float], heading: list[float], speed: list[float],
                 length: list[float], width: list[float], lane: list[int], vclass: list[str]) -> None:
        self.ids, self.x, self.y, self.heading, self.speed = ids, list(x), list(y), list(heading), list(speed)
        self.length, self.width, self.lane, self.vclass = list(length), list(width), list(lane), vclass
        self._arrays: TrafficArrays | None = None

    @classmethod
    def adopt(cls, ids: list[str], x: list[float], y: list[float], heading: list[float], speed: list[float],
              length: list[float], width: list[float], lane: list[int], vclass: list[str]) -> Traffic:
        """The same as the constructor without its copies: the lists become the Traffic's own, so the
        caller must not change them afterwards (the env's per-step read, which builds them fresh and
        shares the per-vehicle sizes between steps while the set of vehicles stays the same)."""
        tr = cls.__new__(cls)
        tr.ids, tr.x, tr.y, tr.heading, tr.speed = ids, x, y, heading, speed
        tr.length, tr.width, tr.lane, tr.vclass, tr._arrays = length, width, lane, vclass, None
        return tr

    def __len__(self) -> int:
        return len(self.ids)

    def arrays(self) -> TrafficArrays:
        if self._arrays is None:
            self._arrays = TrafficArrays(*(np.array(v, dtype=np.float64) for v in (
                self.x, self.y, self.heading, self.speed, self.length, self.width)))
        return self._arrays


@dataclass(frozen=True)
class TrafficArrays:
    """numpy (K,) views of Traffic's per-vehicle values."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray


@dataclass
class EgoFrame:
    """Ego quantities the observation needs (scalars, SI units)."""

    x: float
    y: float
    heading: float
    speed: float
    steer: float
    accel_cmd: float
    s: float
    d: float
    lane_offset: float
    heading_error: float
    goal_s: float


SLOT_ORDERS = ("nearest", "lanes")
LANE_ROLES = ("ahead", "behind", "left ahead", "left behind", "right ahead", "right behind")
_ROLE_BASE = {0: 0, 1: 2, -1: 4}  # lane relative to the ego's (+1 = left) -> its "ahead" block


def check_slots(slots: str, name: str) -> None:
    """ValueError naming the option (``name``) when ``slots`` is not one of SLOT_ORDERS."""
    if slots not in SLOT_ORDERS:
        raise ValueError(f"{name} must be one of {SLOT_ORDERS}, got {slots!r}")


def kinematic_size(k_nearest: int) -> int:
    return EGO_FEATURES + VEHICLE_FEATURES * k_nearest


def kinematic_obs(ego: EgoFrame, traffic: Traffic, road: Road, k_nearest: int, max_speed: float,
                  max_steer: float, goal_distance: float, gaps: bool = False, ego_length: float = 4.5,
                  ego_width: float = 1.8, slots: str = "nearest") -> np.ndarray:
    """The kinematic observation vector (see the module docstring), float32 (12 + 9 K,).

    Built as one Python list and converted once: at a handful of vehicles one fused loop over
    them and a single np.array call cost less than numpy per feature or a slice write per block."""
    hw = road.half_width
    heading = road.heading
    n, spacing = len(road.s), float(road.s[1])
    es, eh = ego.s, ego.heading
    look = []
    for ahead_m in (5.0, 15.0, 30.0):
        i = min(int(round((es + ahead_m) / spacing)), n - 1) if es + ahead_m > 0 else 0
        look.append(((float(heading[i]) - eh + math.pi) % (2 * math.pi) - math.pi) / 0.5)
    vals = [ego.speed / max_speed, ego.steer / max_steer, ego.lane_offset / (0.5 * road.lane_width), ego.d / hw,
            ego.heading_error / 0.5, (ego.goal_s - es) / goal_distance, look[0], look[1], look[2],
            (hw - ego.d) / hw, (hw + ego.d) / hw, ego.accel_cmd]
    vals.extend([0.0] * (VEHICLE_FEATURES * k_nearest))
    m = len(traffic)
    if m and k_nearest:
        c, s, ex, ey, ev = math.cos(eh), math.sin(eh), ego.x, ego.y, ego.speed
        xs, ys, lens, wids = traffic.x, traffic.y, traffic.length, traffic.width
        fwd, left, d2, ahead = [0.0] * m, [0.0] * m, [0.0] * m, [True] * m
        hl, hwe = 0.5 * ego_length, 0.5 * ego_width
        for i in range(m):
            dx, dy = xs[i] - ex, ys[i] - ey
            f, y = c * dx + s * dy, c * dy - s * dx  # ego frame: x forward, y left
            ahead[i] = f >= 0.0  # by centres, before the gaps shorten them
            if gaps:  # bumper to bumper, per axis (the sign says ahead/behind, left/right)
                af, ay = abs(f) - hl - 0.5 * lens[i], abs(y) - hwe - 0.5 * wids[i]
                f, y = copysign(af if af > 0.0 else 0.0, f), copysign(ay if ay > 0.0 else 0.0, y)
            fwd[i], left[i], d2[i] = f, y, f * f + y * y
        ranked = sorted(range(m), key=d2.__getitem__)
        if slots == "lanes":  # block j holds role LANE_ROLES[j], nearest first within the role
            blocks: list[int | None] = [None] * len(LANE_ROLES)
            ego_lane = road.lane_of(ego.d)
            lanes = traffic.lane
            for i in ranked:
                base = _ROLE_BASE.get(lanes[i] - ego_lane)  # SUMO lane indices grow to the left
                if base is None:  # two lanes away
                    continue
                j = base + (0 if ahead[i] else 1)
                if blocks[j] is None:
                    blocks[j] = i
        else:
            blocks = ranked[:k_nearest]
        hd, sp = traffic.heading, traffic.speed
        for j, i in enumerate(blocks):
            if i is None:
                continue
            dpsi = hd[i] - eh
            cd, sd, v = math.cos(dpsi), math.sin(dpsi), sp[i]
            o = EGO_FEATURES + VEHICLE_FEATURES * j
            vals[o:o + VEHICLE_FEATURES] = (1.0, fwd[i] / 30.0, left[i] / 30.0, (v * cd - ev) / 10.0, v * sd / 10.0,
                                            cd, sd, lens[i] / 10.0, wids[i] / 3.0)
    out = np.array(vals, np.float32)
    np.minimum(out, OBS_CLIP, out=out)  # np.clip's Python wrapper costs ~5 us at this size
    np.maximum(out, -OBS_CLIP, out=out)
    return out


class BevRasteriser:
    """Ego-centred top-down raster; the static layers are sampled from a precomputed RoadRaster.

    Static layers: one gather per pixel from a packed uint8 copy of the raster (bit 0
    drivable, bit 1 marking, bit 2 beyond the goal; the goal bit is rebuilt only when
    the goal moves), unpacked with bit operations.  Vehicles are splatted: each body
    is a template of sample points spaced half a pixel apart, transformed for all
    vehicles at once, so the cost does not grow with Python loops over vehicles.
    """

    def __init__(self, raster: RoadRaster, size: int = 64, resolution: float = 0.75, ego_row: int = 48,
                 max_speed: float = 10.0, ego_length: float = 4.5, ego_width: float = 1.8) -> None:
        if not 0 <= ego_row < size:
            raise ValueError(f"bev ego_row must be in [0, {size}), got {ego_row}")
        self.raster = raster
        self.size, self.resolution, self.ego_row, self.max_speed = size, resolution, ego_row, max_speed
        rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
        fwd = (ego_row - rows) * resolution  # H x W, metres ahead of the ego
        left = (0.5 * size - cols - 0.5) * resolution  # H x W, metres to the left
        # float32 is exact enough here (cell indices < 2^12, error ~1e-4 cell) and halves the work.
        self._fwd_rows = (fwd[:, 0] / raster.resolution).astype(np.float32)[:, None]  # H x 1 cells ahead
        self._left_cols = (left[0, :] / raster.resolution).astype(np.float32)[None, :]  # 1 x W cells left
        self._pad = np.zeros((size + 2) * (size + 2), np.float32)  # vehicle layer with a 1-pixel border
        self.ego_mask = (np.abs(fwd) <= 0.5 * ego_length) & (np.abs(left) <= 0.5 * ego_width)
        self.radius = math.hypot(max(ego_row, size - ego_row), 0.5 * size) * resolution + 15.0
        self._packed_base = (raster.drivable > 0).astype(np.uint8) | ((raster.markings > 0).astype(np.uint8) << 1)
        self._packed = self._packed_base
        self._packed_goal: float | None = None
        self._tpl_key: list[str] | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        return BEV_CHANNELS, self.size, self.size

    def _packed_for(self, goal_s: float) -> np.ndarray:
        if self._packed_goal != goal_s:
            beyond = (self.raster.s >= goal_s) & (self.raster.drivable > 0)
            self._packed = self._packed_base | (beyond.astype(np.uint8) << 2)
            self._packed_goal = goal_s
        return self._packed

    def __call__(self, ego_x: float, ego_y: float, ego_heading: float, ego_speed: float, goal_s: float,
                 traffic: Traffic) -> np.ndarray:
        """The BEV observation (4, H, W) float32."""
        n = self.size
        c, s = math.cos(ego_heading), math.sin(ego_heading)
        packed, ri = self._cells(ego_x, ego_y, c, s, goal_s)
        out = np.empty((BEV_CHANNELS, n, n), np.float32)
        codes = packed.ravel()[ri]  # (H*W,) uint8
        flat = out.reshape(BEV_CHANNELS, -1)
        np.bitwise_and(codes, 1, out=flat[0], casting="unsafe")
        np.bitwise_and(codes >> 1, 1, out=flat[1], casting="unsafe")
        np.right_shift(codes, 2, out=flat[2], casting="unsafe")
        self._vehicles(out[3], ego_x, ego_y, ego_speed, c, s, traffic)
        return out

    def _vehicles(self, veh: np.ndarray, ego_x: float, ego_y: float, ego_speed: float, c: float, s: float,
                  traffic: Traffic) -> None:
        """Fill the vehicle channel ``veh`` (H, W): the ego by its speed, the traffic splatted around it."""
        veh.fill(0.0)
        veh[self.ego_mask] = 0.25 + 0.75 * min(ego_speed / self.max_speed, 1.0)
        if len(traffic):
            self._splat(veh, traffic, ego_x, ego_y, c, s)

    def _cells(self, ego_x: float, ego_y: float, c: float, s: float, goal_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The packed static raster for ``goal_s`` and the flat index (H*W,) int32 of the world cell
        under each pixel of the ego-centred view (heading cos ``c``, sin ``s``), clipped to the raster."""
        rs = self.raster
        packed = self._packed_for(goal_s)
        rows, cols = packed.shape
        # World cell of each pixel, separable: (H, 1) row term + (1, W) column term.
        ci = (((ego_x - rs.x0) / rs.resolution + c * self._fwd_rows) - s * self._left_cols).astype(np.int32).ravel()
        ri = (((ego_y - rs.y0) / rs.resolution + s * self._fwd_rows) + c * self._left_cols).astype(np.int32).ravel()
        _clip(ci, 0, cols - 1, out=ci)
        _clip(ri, 0, rows - 1, out=ri)
        ri *= cols
        ri += ci
        return packed, ri

    def _template(self, traffic: Traffic) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body sample points (P,) along, (P,) lateral in each vehicle's frame, and their owner (P,)."""
        if traffic.ids != self._tpl_key:
            step = 0.5 * self.resolution
            along, lat, owner = [], [], []
            for k in range(len(traffic)):
                hl, hw = 0.5 * traffic.length[k], 0.5 * traffic.width[k]
                a = np.linspace(-hl, hl, max(2, int(math.ceil(2 * hl / step)) + 1))
                b = np.linspace(-hw, hw, max(2, int(math.ceil(2 * hw / step)) + 1))
                aa, bb = np.meshgrid(a, b, indexing="ij")
                along.append(aa.ravel())
                lat.append(bb.ravel())
                owner.append(np.full(aa.size, k))
            self._tpl = (np.concatenate(along), np.concatenate(lat), np.concatenate(owner))
            self._tpl_key = list(traffic.ids)
        return self._tpl

    def _splat(self, veh: np.ndarray, tr: Traffic, ex: float, ey: float, c: float, s: float) -> None:
        along, lat, owner = self._template(tr)
        arr = tr.arrays()
        n, inv = self.size, 1.0 / self.resolution
        dx, dy = arr.x - ex, arr.y - ey
        # vehicle centres in BEV pixel units (+1.5: nearest pixel, shifted into the padded buffer)
        row_k = (self.ego_row + 1.5) - (c * dx + s * dy) * inv
        col_k = (0.5 * n + 1.0) - (c * dy - s * dx) * inv
        dpsi = arr.heading - math.atan2(s, c)
        ck, sk = (np.cos(dpsi) * inv)[owner], (np.sin(dpsi) * inv)[owner]
        r = row_k[owner] - (ck * along - sk * lat)
        col = col_k[owner] - (sk * along + ck * lat)
        _clip(r, 0.0, n + 1.0, out=r)  # outside the view -> the border, discarded below
        _clip(col, 0.0, n + 1.0, out=col)
        flat = r.astype(np.int64) * (n + 2) + col.astype(np.int64)
        pad = self._pad
        pad.fill(0.0)
        pad[flat] = (0.25 + 0.75 * np.minimum(arr.speed / self.max_speed, 1.0))[owner]
        body = pad.reshape(n + 2, n + 2)[1:-1, 1:-1]
        np.maximum(veh, body, out=veh)  # keep the ego drawn underneath
