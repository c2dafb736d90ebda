// Client-side prediction: the page moves the held ego with the operator's own input at once, with the
// env's kinematic bicycle model (hiril/env/kinematics.py, the same Euler step, the same parameters, sent
// in the road message), and reconciles when the worker's authoritative state arrives (docs/console.md).
//
// Timeline: every authoritative state k was published by the worker at t_ns; the page maps it onto its
// own clock (the smallest arrival - t_ns seen: clock offset plus the fastest transit), so transit jitter
// moves no ego. A paced worker takes inputs for dt of wall-clock time, then steps SUMO (which takes a
// while) before it publishes, so its simulated time runs slower than the wall clock: the page runs its
// prediction at the worker's measured pace (dt per interval between consecutive states' t_ns, averaged)
// and at most AHEAD_STEPS steps beyond the last state (a worker that stalls stops its ego there).
// From that moment on the ego is integrated with the command the worker applies: the page's
// input while a driving key is held, the gate's fallback [0, -1] (brake) while none is, split like the
// worker splits its steps: at the step boundaries (every dt) and at every input change (late binding).
// Reconciliation: when a state arrives the drawn pose keeps its place (the difference to the new
// prediction becomes an offset) and the offset is paid off at no more than SNAP_M per frame, so the
// largest visible snap, the drawn ego moving more than its own motion between two frames, is SNAP_M
// (SNAP_RAD in heading); an offset over RESET_M (or RESET_RAD) is not a prediction error but a jump (a new
// episode, a teleport): the view resets to the state and counts it (stats.resets).
"use strict";

const SNAP_M = 0.1, SNAP_RAD = 0.01, RESET_M = 2.0, RESET_RAD = 0.3, DECAY_MS = 120, AHEAD_STEPS = 2;
const FALLBACK = { steer: 0, accel: -1 };  // what the gate's safe fallback drives while no key is held

function wrap(a) { return ((a + Math.PI) % (2 * Math.PI) + 2 * Math.PI) % (2 * Math.PI) - Math.PI; }

// One step of the kinematic bicycle model, as hiril.env.kinematics.bicycle_step (delta rad, accel m/s^2).
function bicycleStep(x, y, psi, v, delta, accel, dt, m) {
  const vNew = Math.min(Math.max(v + accel * dt, 0), m.max_speed);
  const beta = Math.atan((m.rear_to_cg / m.wheelbase) * Math.tan(delta));
  const xNew = x + vNew * Math.cos(psi + beta) * dt, yNew = y + vNew * Math.sin(psi + beta) * dt;
  const psiNew = psi + (vNew / m.rear_to_cg) * Math.sin(beta) * dt;
  return [xNew, yNew, (psiNew + Math.PI) - 2 * Math.PI * Math.floor((psiNew + Math.PI) / (2 * Math.PI)) - Math.PI, vNew];
}
const steerAngle = (a, m) => a * m.max_steer;
const acceleration = (a, m) => a * (a >= 0 ? m.max_accel : m.max_brake);

// The pose at t1 (ms) of ego {x, y, heading, speed} at t0, driven by cmds: [{t (ms), steer, accel}] in time
// order, each in force from its t on (the last one before t0 at t0); pieces split at t0 + k * dt and at
// every command change, each integrated with one bicycleStep of its length (as DriveEnv.step does).
function predict(ego, t0, t1, cmds, m, dtS) {
  let x = ego.x, y = ego.y, psi = ego.heading, v = ego.speed;
  if (!(t1 > t0)) return { x, y, heading: psi, speed: v, steer: ego.steer };
  let i = 0;
  while (i + 1 < cmds.length && cmds[i + 1].t <= t0) i++;
  let cmd = cmds.length ? cmds[i] : FALLBACK;
  let t = t0;
  const stepMs = 1000 * dtS;
  let nextStep = t0 + stepMs;
  while (t < t1) {
    const nextCmd = i + 1 < cmds.length ? cmds[i + 1].t : Infinity;
    const end = Math.min(t1, nextStep, nextCmd);
    [x, y, psi, v] = bicycleStep(x, y, psi, v, steerAngle(cmd.steer, m), acceleration(cmd.accel, m), (end - t) / 1000, m);
    t = end;
    if (t >= nextStep) nextStep += stepMs;
    if (t >= nextCmd) { i++; cmd = cmds[i]; }
  }
  return { x, y, heading: psi, speed: v, steer: steerAngle(cmd.steer, m) };
}

class Predictor {
  constructor() { this.reset(); }

  reset() {
    if (this.stats) this.total = this.summary();  // the figures of every lease of this page, for the benchmark
    this.base = null; this.baseT = 0; this.key = ""; this.cmds = []; this.offset = { x: 0, y: 0, h: 0 };
    this.pending = null; this.lastFrame = null; this.clockOff = Infinity; this.log = [];
    this.rate = 1; this.prevState = null;  // the worker's pace: simulated / wall-clock time
    this.stats = { states: 0, reconciled: 0, resets: 0, maxSnapM: 0, maxSnapRad: 0, errs: [], frames: 0, rate: 1 };
  }

  // This lease's figures and those of the leases before it, together.
  summary() {
    const a = this.total, b = this.stats;
    if (!a) return { ...b, errs: [...b.errs] };
    return { states: a.states + b.states, reconciled: a.reconciled + b.reconciled, resets: a.resets + b.resets,
             maxSnapM: Math.max(a.maxSnapM, b.maxSnapM), maxSnapRad: Math.max(a.maxSnapRad, b.maxSnapRad),
             errs: a.errs.concat(b.errs).slice(-5000), frames: a.frames + b.frames, rate: b.states ? b.rate : a.rate };
  }

  // The command the worker applies from page time t on (input while a key is held, else the fallback).
  input(t, a) {
    const c = a.active ? { t, steer: a.steer, accel: a.accel } : { t, ...FALLBACK };
    const last = this.cmds[this.cmds.length - 1];
    if (last && last.steer === c.steer && last.accel === c.accel) return false;
    this.cmds.push(c);
    return true;
  }

  // Page time (ms, performance.now()) at which a state published at tNs (worker epoch ns) holds.
  stateTime(tNs, arrived) {
    if (!tNs) return arrived;
    const epochArrived = performance.timeOrigin + arrived, pub = tNs / 1e6;
    this.clockOff = Math.min(this.clockOff, epochArrived - pub);
    return pub + this.clockOff - performance.timeOrigin;
  }

  // A new authoritative ego state of worker/episode `key` (held by this page), valid at page time t;
  // taken in at the next frame.
  state(ego, t, key, model, dt, step) {
    this.pending = { ego: { x: ego.x, y: ego.y, heading: ego.heading, speed: ego.speed, steer: ego.steer }, t, key,
                     model, dt };
    const prev = this.prevState;
    if (prev && prev.key === key && step === prev.step + 1 && t > prev.t) {  // the worker's pace, averaged
      const r = Math.min(1, Math.max(0.25, (1000 * dt) / (t - prev.t)));
      this.rate += 0.2 * (r - this.rate); this.stats.rate = this.rate;
    }
    this.prevState = { key, step, t };
    this.stats.states += 1;
  }

  // The prediction at page time t, on the worker's simulated clock from the base state on.
  raw(t) {
    const b = this.baseT, r = this.rate, sim = (x) => (x <= b ? x : b + (x - b) * r);
    const t1 = Math.min(sim(t), b + AHEAD_STEPS * 1000 * this.dt);
    return predict(this.base, b, t1, this.cmds.map((c) => ({ ...c, t: sim(c.t) })), this.model, this.dt);
  }

  drawn(t) {
    const p = this.raw(t);
    return { ...p, x: p.x + this.offset.x, y: p.y + this.offset.y, heading: wrap(p.heading + this.offset.h) };
  }

  // The pose to draw at page time t. A state that came since the last frame becomes the base; the pose
  // the last frame's base and offset give at t (`cont`: where the ego goes with nothing new) stays, the
  // difference becomes the offset, and the offset is paid off by at most SNAP_M / SNAP_RAD a frame
  // (exponentially, DECAY_MS, while it is small). log: per frame {t, x, y, h, cx, cy, ch} (drawn and cont).
  frame(t) {
    const p = this.pending, st = this.stats;
    let cont = this.base ? this.drawn(t) : null;
    if (p) {
      this.pending = null;
      const old = this.base ? this.raw(t) : null;  // the last base's own prediction, for the error statistics
      this.model = p.model; this.dt = p.dt;
      const fresh = !this.base || p.key !== this.key;
      this.base = p.ego; this.baseT = Math.min(p.t, t); this.key = p.key;
      while (this.cmds.length > 1 && this.cmds[1].t <= this.baseT) this.cmds.shift();  // they act no more
      this.offset = { x: 0, y: 0, h: 0 };
      if (fresh) { cont = null; st.resets += 1; } else {
        const r = this.raw(t), off = { x: cont.x - r.x, y: cont.y - r.y, h: wrap(cont.heading - r.heading) };
        const err = Math.hypot(off.x, off.y);  // what is to be paid off (with what was left of the last offset)
        st.errs.push(Math.hypot(old.x - r.x, old.y - r.y)); if (st.errs.length > 2000) st.errs.shift();
        if (err > RESET_M || Math.abs(off.h) > RESET_RAD) { cont = null; st.resets += 1; } else {
          this.offset = off; st.reconciled += 1;
        }
      }
    }
    if (!this.base) return null;
    const dtMs = this.lastFrame == null ? 0 : Math.max(0, t - this.lastFrame), o = this.offset, n = Math.hypot(o.x, o.y);
    if (n > 0 || o.h !== 0) {
      const k = 1 - Math.exp(-dtMs / DECAY_MS);
      const cut = Math.min(n * k, SNAP_M), cutH = Math.sign(o.h) * Math.min(Math.abs(o.h) * k, SNAP_RAD);
      if (n > 0) { o.x -= (o.x / n) * cut; o.y -= (o.y / n) * cut; }
      o.h -= cutH;
      st.maxSnapM = Math.max(st.maxSnapM, cut); st.maxSnapRad = Math.max(st.maxSnapRad, Math.abs(cutH));
    }
    this.lastFrame = t; st.frames += 1;
    const d = this.drawn(t);
    if (cont) {
      this.log.push({ t, x: d.x, y: d.y, h: d.heading, cx: cont.x, cy: cont.y, ch: cont.heading });
      if (this.log.length > 2000) this.log.shift();
    }
    return d;
  }
}

if (typeof window !== "undefined") {
  window.hirilPredict = { bicycleStep, predict, Predictor, wrap, SNAP_M, SNAP_RAD, RESET_M, RESET_RAD, FALLBACK };
}
