"""The console's intention compiled by numba: the rollout and its DU in one call (docs/console.md).

:func:`hiril.gate.intention.roll_policy` in Python, with the NumPy mirror's actor and critic, spends
its time in some 600 small calls per intention (20 bicycle-model steps, 20 road projections, three
observations with their traffic, three actor evaluations, a DU call), not in arithmetic. Here
:func:`roll` runs the whole rollout of the console's intention (constant-velocity traffic, no
collision test) in one compiled call, :func:`du` scores DU, and :func:`plan` does both, with the
planner's own random draws made in NumPy as before. The gate wakes for a person's step with cold
caches, where every distinct Python call costs tens of microseconds: one call is what makes it
cheap (docs/console.md has the measurements). They follow the functions they mirror,
operation for operation:

* :func:`hiril.env.kinematics.bicycle_step` (the env's ego model),
* :meth:`hiril.env.road.Road.project` with a hint (the walk to the nearest sample),
* :func:`hiril.gate.intention.predict_traffic` (constant velocity in the road's frame),
* :func:`hiril.env.observation.kinematic_obs` (the observation, both slot orders, gaps or not),
* :meth:`hiril.nets.fast.FastPolicy.actor` and ``critic_z`` with :func:`hiril.risk.du_numpy`, on
  views of the same weights (so weight loads are seen, as by the mirror).

tests/console/test_intention_compiled.py checks them against those functions on real SUMO states:
up to the policy's first decision the path is bit for bit the Python one, and so is the observation
function; the other vehicles read back from an observation can differ in the last bit (libm's
hypot against CPython's), and the network sums are reassociated (vectorised) in float32, so the
actions, and the path after a decision, agree to about 1e-6, and DU to 1e-5 (relative). The
look-ahead takeover (hiril.gate.intention.Lookahead, a decision, with a collision test and optional
IDM traffic) keeps the Python rollout.

numba is a dependency (pyproject.toml); where it cannot be imported, :data:`AVAILABLE` is False and
the intention keeps the Python loop (``--no-intention-compiled`` chooses it too). The first use
in a fresh install compiles (about 5-10 s, once: numba caches the machine code beside this file, or
in its user cache where that is read-only); the gate does it at start-up (:func:`warm_up`), before
any worker is served.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:  # optional: the Python loop serves instead
    numba = None

AVAILABLE = numba is not None
"""Whether numba is installed (the compiled rollout can be used)."""

HORIZON, OFF_ROAD, GOAL = 1, 2, 3
"""Why :func:`roll` ended: hiril.gate.intention.ENDS[code - 1] (horizon, off_road, goal)."""
DU_MODES = ("dual", "epistemic", "aleatoric")
"""hiril.risk.DUMode values by the code :func:`du` takes."""

_PI = math.pi
_TWO_PI = 2 * math.pi
EGO_FEATURES, VEHICLE_FEATURES = 12, 9  # hiril.env.observation's (a test checks they agree)
OBS_CLIP = 5.0


def _compile(fn, **flags):
    if numba is None:
        return fn
    try:
        return numba.njit(cache=True, nogil=True, **flags)(fn)
    except RuntimeError:  # numba finds no writable cache directory: compile in every process instead
        return numba.njit(nogil=True, **flags)(fn)


def _jit(fn):
    return _compile(fn)


def _jit_reassoc(fn):  # sums may be reordered: vectorised dot products (float32, a few ulp)
    return _compile(fn, fastmath={"reassoc", "contract"})


@_jit
def _wrap(a):
    return (a + _PI) % _TWO_PI - _PI


@_jit
def _lane_of(d, half_width, lane_width, num_lanes):
    idx = int(math.floor((d + half_width) / lane_width))
    return min(max(idx, 0), num_lanes - 1)


@_jit
def _lane_offset(lane, num_lanes, lane_width):
    """Road.lane_offset: the lateral offset d of lane ``lane``'s centre."""
    return (lane - 0.5 * (num_lanes - 1)) * lane_width


@_jit
def _round_index(x):
    """Python's int(round(x)) (round half to even)."""
    return int(np.rint(x))


@_jit
def _observe(out, x, y, psi, v, steer, accel_cmd, s, d, idx, t, veh, pts, heading, spacing, half_width,
             lane_width, num_lanes, k_nearest, gaps, lanes_slots, ego_length, ego_width, max_speed, max_steer,
             goal_s, goal_distance):
    """kinematic_obs of the ego (x, y, psi, v; steer angle, accel command; s, d, nearest sample idx)
    among the vehicles ``veh`` [M, 7] (s, d, err, speed, length, width, lane now) rolled ``t`` s by
    predict_traffic, written into ``out`` [12 + 9 K] float32."""
    n = heading.shape[0]
    last = n - 1
    ego_lane = _lane_of(d, half_width, lane_width, num_lanes)
    lane_off = d - _lane_offset(ego_lane, num_lanes, lane_width)
    err = _wrap(psi - heading[idx])
    vals = np.zeros(EGO_FEATURES + VEHICLE_FEATURES * k_nearest)
    for j, ahead_m in enumerate((5.0, 15.0, 30.0)):
        i = min(_round_index((s + ahead_m) / spacing), n - 1) if s + ahead_m > 0 else 0
        vals[6 + j] = _wrap(heading[i] - psi) / 0.5
    vals[0] = v / max_speed
    vals[1] = steer / max_steer
    vals[2] = lane_off / (0.5 * lane_width)
    vals[3] = d / half_width
    vals[4] = err / 0.5
    vals[5] = (goal_s - s) / goal_distance
    vals[9] = (half_width - d) / half_width
    vals[10] = (half_width + d) / half_width
    vals[11] = accel_cmd
    m = veh.shape[0]
    if m and k_nearest:
        c, sn = math.cos(psi), math.sin(psi)
        hl, hwe = 0.5 * ego_length, 0.5 * ego_width
        fwd, left, d2 = np.empty(m), np.empty(m), np.empty(m)
        ahead = np.empty(m, np.bool_)
        hd, lanes = np.empty(m), np.empty(m, np.int64)
        for i in range(m):
            # predict_traffic: the vehicle t s on along the road, then placed as _placed does
            vs = veh[i, 0] + veh[i, 3] * math.cos(veh[i, 2]) * t
            k = min(max(_round_index(vs / spacing), 0), last)
            ds = vs - k * spacing
            vd = veh[i, 1]
            vx = pts[k, 0] + ds * pts[k, 2] - vd * pts[k, 3]
            vy = pts[k, 1] + ds * pts[k, 3] + vd * pts[k, 2]
            hd[i] = heading[k] + veh[i, 2]
            lanes[i] = int(veh[i, 6])
            dx, dy = vx - x, vy - y
            f, yl = c * dx + sn * dy, c * dy - sn * dx
            ahead[i] = f >= 0.0
            if gaps:
                af, ay = abs(f) - hl - 0.5 * veh[i, 4], abs(yl) - hwe - 0.5 * veh[i, 5]
                f = math.copysign(af if af > 0.0 else 0.0, f)
                yl = math.copysign(ay if ay > 0.0 else 0.0, yl)
            fwd[i], left[i], d2[i] = f, yl, f * f + yl * yl
        ranked = np.argsort(d2, kind="mergesort")  # stable, as sorted()
        blocks = np.full(k_nearest, -1, np.int64)
        if lanes_slots:
            for r in range(m):
                i = ranked[r]
                rel = lanes[i] - ego_lane
                if rel == 0:
                    base = 0
                elif rel == 1:
                    base = 2
                elif rel == -1:
                    base = 4
                else:  # two lanes away
                    continue
                j = base + (0 if ahead[i] else 1)
                if j < k_nearest and blocks[j] < 0:
                    blocks[j] = i
        else:
            for r in range(min(m, k_nearest)):
                blocks[r] = ranked[r]
        for j in range(k_nearest):
            i = blocks[j]
            if i < 0:
                continue
            dpsi = hd[i] - psi
            cd, sd, sp = math.cos(dpsi), math.sin(dpsi), veh[i, 3]
            o = EGO_FEATURES + VEHICLE_FEATURES * j
            vals[o] = 1.0
            vals[o + 1] = fwd[i] / 30.0
            vals[o + 2] = left[i] / 30.0
            vals[o + 3] = (sp * cd - v) / 10.0
            vals[o + 4] = sp * sd / 10.0
            vals[o + 5] = cd
            vals[o + 6] = sd
            vals[o + 7] = veh[i, 4] / 10.0
            vals[o + 8] = veh[i, 5] / 3.0
    for j in range(vals.shape[0]):
        out[j] = min(max(vals[j], -OBS_CLIP), OBS_CLIP)


@_jit
def _project(x, y, hint, pts, road_s):
    """Road.project(x, y, hint) for a hint >= 0: (s, d, nearest sample)."""
    last = pts.shape[0] - 1
    idx = hint
    best = (x - pts[idx, 0]) ** 2 + (y - pts[idx, 1]) ** 2
    for direction in (1, -1):
        while 0 <= idx + direction <= last:
            dist = (x - pts[idx + direction, 0]) ** 2 + (y - pts[idx + direction, 1]) ** 2
            if dist >= best:
                break
            idx, best = idx + direction, dist
    ddx, ddy = x - pts[idx, 0], y - pts[idx, 1]
    tx, ty = pts[idx, 2], pts[idx, 3]
    return road_s[idx] + ddx * tx + ddy * ty, tx * ddy - ty * ddx, idx


@_jit
def _read_obs(obs, pts, heading, road_s, spacing, half_width, lane_width, num_lanes, goal_s, goal_distance,
              k_nearest, gaps, lanes_slots, ego_length, ego_width, max_speed, alongside):
    """hiril.gate.intention.ego_from_obs and traffic_from_obs of a kinematic observation ``obs`` [D]:
    (the ego state [7]: x, y, psi, v, s, d, nearest sample; its steer and accel commands; the vehicles
    [M, 7]: s, d, err, speed, length, width, lane)."""
    n = pts.shape[0]
    s = goal_s - float(obs[5]) * goal_distance
    d = float(obs[3]) * half_width
    i = min(max(_round_index(s / spacing), 0), n - 1)  # _point: Road.point_at on the samples
    ds = s - i * spacing
    x = pts[i, 0] + ds * pts[i, 2] - d * pts[i, 3]
    y = pts[i, 1] + ds * pts[i, 3] + d * pts[i, 2]
    psi = _wrap(heading[i] + float(obs[4]) * 0.5)
    v = float(obs[0]) * max_speed
    state = np.array([x, y, psi, v, s, d, float(i)])
    c, sn = math.cos(psi), math.sin(psi)
    err_ego = _wrap(psi - heading[i])
    ce, se = math.cos(err_ego), math.sin(err_ego)
    hl, hw = 0.5 * ego_length, 0.5 * ego_width
    ego_lane = _lane_of(d, half_width, lane_width, num_lanes)
    veh = np.empty((k_nearest, 7))
    m = 0
    for j in range(k_nearest):
        o = EGO_FEATURES + VEHICLE_FEATURES * j
        if float(obs[o]) <= 0.5:
            continue
        length, width = float(obs[o + 7]) * 10.0, float(obs[o + 8]) * 3.0
        fwd, left = float(obs[o + 1]) * 30.0, float(obs[o + 2]) * 30.0
        if gaps:  # gap -> centre offset (traffic_from_obs)
            if fwd != 0:
                fwd = math.copysign(abs(fwd) + hl + 0.5 * length, fwd)
            elif lanes_slots:  # alongside, on the side of the ego's centre its block says
                fwd = alongside * (hl + 0.5 * length)
                fwd = fwd if j % 2 == 0 else -fwd
            left = math.copysign(abs(left) + hw + 0.5 * width, left) if left != 0 else 0.0
        vx_w, vy_w = x + c * fwd - sn * left, y + sn * fwd + c * left
        hint = min(max(i + _round_index((ce * fwd - se * left) / spacing), 0), n - 1)
        vs, vd, k = _project(vx_w, vy_w, hint, pts, road_s)
        vx, vy = float(obs[o + 3]) * 10.0 + v, float(obs[o + 4]) * 10.0
        if lanes_slots:
            lane = ego_lane + (0 if j < 2 else (1 if j < 4 else -1))  # _ROLE_LANE
        else:
            lane = _lane_of(vd, half_width, lane_width, num_lanes)
        if gaps and lanes_slots and left == 0.0:  # side by side: on its lane's centre line
            vd = _lane_offset(lane, num_lanes, lane_width)
        veh[m, 0], veh[m, 1] = vs, vd
        veh[m, 2] = _wrap(psi + math.atan2(float(obs[o + 6]), float(obs[o + 5])) - heading[k])
        veh[m, 3], veh[m, 4], veh[m, 5], veh[m, 6] = math.hypot(vx, vy), length, width, float(lane)
        m += 1
    return state, float(obs[1]), float(obs[11]), veh[:m]


@_jit_reassoc
def _dense(x, w, b, relu):
    """x [in] @ w.T + b for w [out, in] (a torch Linear's weight), ReLU'd if ``relu``, in float32. The
    sums are reassociated (vectorised), so they differ from NumPy's BLAS in the last bits."""
    out = np.empty(w.shape[0], np.float32)
    for o in range(w.shape[0]):
        acc = np.float32(0.0)
        for k in range(x.shape[0]):
            acc += w[o, k] * x[k]
        acc += b[o]
        out[o] = acc if acc > 0.0 or not relu else np.float32(0.0)
    return out


@_jit
def actor(x, ws, bs):
    """pi(s) = tanh(MLP(x)) for one observation x [D] float32 (hiril.nets.fast.FastPolicy.actor): ``ws``
    the layers' weights [out, in], ``bs`` their biases, ReLU between them."""
    h = x
    n = len(ws)
    for i in range(n):
        h = _dense(h, ws[i], bs[i], i < n - 1)
    return np.tanh(h)


@_jit
def roll(obs0, steer_cmd, accel_cmd, steps, every, dt, pts, heading, road_s, spacing, road_length, half_width,
         lane_width, num_lanes, goal_s, goal_distance, k_nearest, gaps, lanes_slots, alongside, ego_length, ego_width,
         rear_to_cg, wheelbase, max_steer, max_accel, max_brake, max_speed, ws, bs):
    """roll_policy (hiril.gate.intention) from the kinematic observation ``obs0`` [D] float32, with the
    action (``steer_cmd``, ``accel_cmd``) first and :func:`actor` (``ws``, ``bs``) at every ``every``-th
    step after, the ego and the vehicles it shows read back as ego_from_obs and traffic_from_obs do,
    the vehicles moving at constant velocity in the road's frame; no collision test. Returns (the
    points xy [n, 2], headings and speeds [n], the actions [n - 1, 2], the observations of the
    decision points [., D] float32 with their points, the end code: HORIZON, OFF_ROAD or GOAL)."""
    state, _, _, veh = _read_obs(obs0, pts, heading, road_s, spacing, half_width, lane_width, num_lanes, goal_s,
                                 goal_distance, k_nearest, gaps, lanes_slots, ego_length, ego_width, max_speed,
                                 alongside)
    x, y, psi, v, s, d = state[0], state[1], state[2], state[3], state[4], state[5]
    idx = int(state[6])
    xy, hd, sp, acts = np.empty((steps + 1, 2)), np.empty(steps + 1), np.empty(steps + 1), np.empty((steps, 2))
    xy[0, 0], xy[0, 1], hd[0], sp[0] = x, y, psi, v
    seen = np.empty(((steps - 1) // every + 1, obs0.shape[0]), np.float32)
    seen_at = np.zeros(seen.shape[0], np.int64)
    seen[0] = obs0
    code, n_seen, k_end = HORIZON, 1, steps
    steer, accel, delta, acc, beta = 0.0, 0.0, 0.0, 0.0, 0.0
    for k in range(steps):
        if k % every == 0:  # a decision: the proposal at k = 0, pi(s_k) after
            if k:
                a = actor(seen[n_seen - 1], ws, bs)
                steer_cmd, accel_cmd = float(a[0]), float(a[1])
            steer, accel = min(max(steer_cmd, -1.0), 1.0), min(max(accel_cmd, -1.0), 1.0)
            delta = steer * max_steer  # VehicleModel.steer_angle / .acceleration
            acc = accel * (max_accel if accel >= 0.0 else max_brake)
            beta = math.atan(rear_to_cg / wheelbase * math.tan(delta))
        acts[k, 0], acts[k, 1] = steer, accel
        # bicycle_step
        v = min(max(v + acc * dt, 0.0), max_speed)
        x = x + v * math.cos(psi + beta) * dt
        y = y + v * math.sin(psi + beta) * dt
        psi = _wrap(psi + v / rear_to_cg * math.sin(beta) * dt)
        s, d, idx = _project(x, y, idx, pts, road_s)  # the last step's sample as the hint
        xy[k + 1, 0], xy[k + 1, 1], hd[k + 1], sp[k + 1] = x, y, psi, v
        if abs(d) > half_width or not 0.0 <= s <= road_length:
            code, k_end = OFF_ROAD, k + 1
            break
        if s >= goal_s:
            code, k_end = GOAL, k + 1
            break
        if (k + 1) % every == 0 and k + 1 != steps:  # a decision at the next point
            _observe(seen[n_seen], x, y, psi, v, delta, accel, s, d, idx, (k + 1) * dt, veh, pts, heading, spacing,
                     half_width, lane_width, num_lanes, k_nearest, gaps, lanes_slots, ego_length, ego_width,
                     max_speed, max_steer, goal_s, goal_distance)
            seen_at[n_seen] = k + 1
            n_seen += 1
    return xy[:k_end + 1], hd[:k_end + 1], sp[:k_end + 1], acts[:k_end], seen[:n_seen], seen_at[:n_seen], code


@_jit
def du(obs, act, taus, pi_i, emb_w, emb_b, ws, bs, w_mu, w_rho, b_mu, b_rho, eps, mode, sigma_z):
    """DU(s, a) [B] (Eq. 16-20, hiril.risk.du_numpy on hiril.nets.fast.FastPolicy.critic_z) of a BIQN
    critic whose last layer is its one Bayesian layer, with one output, right after the merge: the IQN
    cosine embedding (``pi_i`` = pi * i, ``emb_w`` [d, n_cos], ``emb_b``), the deterministic trunk
    (``ws`` [out, in], ``bs``, ReLU), psi(s, a) * phi(tau), then the head with M weight draws theta_m =
    mu + softplus(rho) * eps_m (Eq. 11, FastPolicy.bayes_samples: ``w_mu``, ``w_rho`` [1, d], ``b_mu``,
    ``b_rho`` [1], ``eps`` [M, 1, d + 1] as FastPolicy.bayes_eps draws them). ``mode``: 0 dual,
    1 epistemic, 2 aleatoric (DU_MODES)."""
    b_rows, n, m = obs.shape[0], taus.shape[0], eps.shape[0]
    d_emb = emb_w.shape[0]
    sp_w, sp_b = np.logaddexp(np.float32(0.0), w_rho[0]), np.logaddexp(np.float32(0.0), b_rho[0])
    head_w, head_b = np.empty((m, d_emb), np.float32), np.empty(m, np.float32)
    for q in range(m):
        for i in range(d_emb):
            head_w[q, i] = w_mu[0, i] + sp_w[i] * eps[q, 0, i]
        head_b[q] = b_mu[0] + sp_b * eps[q, 0, d_emb]
    phi = np.empty((n, d_emb), np.float32)
    for j in range(n):
        phi[j] = _dense(np.cos(taus[j] * pi_i), emb_w, emb_b, True)
    out = np.empty(b_rows)
    z = np.empty((m, n))
    x = np.empty(obs.shape[1] + act.shape[1], np.float32)
    for r in range(b_rows):
        x[:obs.shape[1]] = obs[r]
        x[obs.shape[1]:] = act[r]
        h = x
        for i in range(len(ws)):
            h = _dense(h, ws[i], bs[i], True)
        for j in range(n):
            hp = h * phi[j]
            for q in range(m):
                acc = np.float32(0.0)
                for i in range(d_emb):
                    acc += hp[i] * head_w[q, i]
                z[q, j] = acc + head_b[q]
        out[r] = max(_du_of(z, mode, sigma_z), 0.0)
    return out


@_jit
def du_indices(decided, points):
    """hiril.gate.intention.du_indices of the decided points ``decided`` (k >= 1, ascending) as an array."""
    n = decided.shape[0]
    if points <= 0 or n == 0:
        return decided[:0]
    if n <= points:
        return decided
    if points == 1:
        return decided[n - 1:]
    picked = np.empty(points, np.int64)
    for j in range(points):
        picked[j] = decided[_round_index(j * (n - 1) / (points - 1))]
    return np.unique(picked)


@_jit
def plan(obs0, steer_cmd, accel_cmd, steps, every, dt, pts, heading, road_s, spacing, road_length, half_width,
         lane_width, num_lanes, goal_s, goal_distance, k_nearest, gaps, lanes_slots, alongside, ego_length, ego_width,
         rear_to_cg, wheelbase, max_steer, max_accel, max_brake, max_speed, ws, bs, du_points, taus, pi_i, emb_w,
         emb_b, cws, cbs, w_mu, w_rho, b_mu, b_rho, eps, mode, sigma_z):
    """The console's intention in one call (hiril.gate.intention.IntentionPlanner.plan): :func:`roll`,
    then :func:`du` at :func:`du_indices` of its decided points. Returns (the path xy [n, 2] rounded to
    the mm as it is sent, the end code, the points DU was scored at, their DU)."""
    xy, _, _, acts, seen, seen_at, code = roll(
        obs0, steer_cmd, accel_cmd, steps, every, dt, pts, heading, road_s, spacing, road_length, half_width,
        lane_width, num_lanes, goal_s, goal_distance, k_nearest, gaps, lanes_slots, alongside, ego_length, ego_width,
        rear_to_cg, wheelbase, max_steer, max_accel, max_brake, max_speed, ws, bs)
    at = du_indices(seen_at[1:], du_points)
    rows, row_acts = np.empty((at.shape[0], seen.shape[1]), np.float32), np.empty((at.shape[0], 2), np.float32)
    for r in range(at.shape[0]):
        for q in range(seen_at.shape[0]):
            if seen_at[q] == at[r]:
                rows[r] = seen[q]
        row_acts[r, 0], row_acts[r, 1] = acts[at[r], 0], acts[at[r], 1]
    scored = du(rows, row_acts, taus, pi_i, emb_w, emb_b, cws, cbs, w_mu, w_rho, b_mu, b_rho, eps, mode, sigma_z)
    return np.round(xy, 3), code, at, scored


@_jit
def _du_of(z, mode, sigma_z):
    """hiril.risk.du_numpy of one state's samples z [M, N] (float64)."""
    m, n = z.shape
    row = np.empty(m)
    for q in range(m):
        row[q] = z[q].sum() / n
    grand = row.sum() / m
    aleatoric, ss_e = 0.0, 0.0
    for q in range(m):
        for j in range(n):
            aleatoric += (z[q, j] - row[q]) ** 2
    aleatoric = aleatoric / (m * (n - 1)) + sigma_z
    if mode == 2:
        return aleatoric
    ss_a = 0.0
    for q in range(m):
        ss_a += (row[q] - grand) ** 2
    ss_a *= n
    for j in range(n):
        col = z[:, j].sum() / m
        for q in range(m):
            ss_e += (z[q, j] - row[q] - col + grand) ** 2
    epistemic = (ss_a / (m - 1) - ss_e / ((m - 1) * (n - 1))) / n
    return epistemic if mode == 1 else epistemic + aleatoric


def warm_up(actor_layers: int = 4, trunk_layers: int = 3) -> float:
    """Compile :func:`roll` and :func:`plan` (with :func:`du`) for the argument types hiril.gate.intention passes, with
    an actor of ``actor_layers`` Linear layers and a critic trunk of ``trunk_layers`` (a tuple's length
    is part of its type), or load them from numba's cache: a two-step rollout on a straight road and
    one DU. Returns the seconds it took (0.0 without numba). Called where an IntentionPlanner is
    built, so that the first intention does not stall a gate that is serving workers."""
    if numba is None:
        return 0.0
    import time

    t0 = time.perf_counter()
    n, dim = 201, EGO_FEATURES + VEHICLE_FEATURES * 6
    pts = np.zeros((n, 4))
    pts[:, 0], pts[:, 2] = np.arange(n) * 0.5, 1.0
    road_s = np.arange(n) * 0.5
    ws = tuple(np.zeros((2 if i == actor_layers - 1 else 4, dim if i == 0 else 4), np.float32)
               for i in range(actor_layers))
    bs = tuple(np.zeros(w.shape[0], np.float32) for w in ws)
    obs = np.zeros(dim, np.float32)
    obs[0], obs[5], obs[EGO_FEATURES], obs[EGO_FEATURES + 1], obs[EGO_FEATURES + 7] = 0.5, 0.9, 1.0, 0.3, 0.45
    road = (pts, np.zeros(n), road_s, 0.5, 100.0, 4.8, 3.2, 3, 90.0, 80.0, 6, True, True, 0.5, 4.5, 1.8, 1.35, 2.7,
            0.5, 2.5, 5.0, 10.0)
    roll(obs, 0.0, 0.5, 2, 1, 0.1, *road, ws, bs)
    tw = tuple(np.zeros((4, dim + 2 if i == 0 else 4), np.float32) for i in range(trunk_layers))
    tb = tuple(np.zeros(4, np.float32) for _ in tw)
    plan(obs, 0.0, 0.5, 4, 1, 0.1, *road, ws, bs, 3, np.full(2, 0.5, np.float32), np.ones(3, np.float32),
         np.zeros((4, 3), np.float32), np.zeros(4, np.float32), tw, tb, np.zeros((1, 4), np.float32),
         np.zeros((1, 4), np.float32), np.zeros(1, np.float32), np.zeros(1, np.float32),
         np.zeros((2, 1, 5), np.float32), 0, 0.0)
    return time.perf_counter() - t0
