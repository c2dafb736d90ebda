// Top-down view: ego-centred, ego heading up, metres -> pixels. Pure drawing from Scene dicts
// (hiril.env.Scene.to_dict(): x/y vehicle centres in metres, heading rad counter-clockwise from +x).
"use strict";

const PX_PER_M = 7;

function lerp(a, b, u) { return a + (b - a) * u; }
function lerpAngle(a, b, u) {
  let d = b - a;
  while (d > Math.PI) d -= 2 * Math.PI;
  while (d < -Math.PI) d += 2 * Math.PI;
  return a + d * u;
}

// Scene between prev and cur (u in [0, 1]); vehicles matched by id.
function interpolate(prev, cur, u) {
  if (!prev || !cur || prev.step + 1 !== cur.step) return cur;
  const mix = (p, c) => ({ ...c, x: lerp(p.x, c.x, u), y: lerp(p.y, c.y, u), heading: lerpAngle(p.heading, c.heading, u) });
  const byId = new Map(prev.others.map((o) => [o.id, o]));
  return { ...cur, ego: mix(prev.ego, cur.ego), others: cur.others.map((o) => (byId.has(o.id) ? mix(byId.get(o.id), o) : o)) };
}

// SUMO signal state characters -> colour of a stop line (r red, y yellow, g/G green, o/O off, u red-yellow).
function signalColour(c) {
  if (c === "r" || c === "R" || c === "s") return "#ff1744";
  if (c === "y" || c === "Y") return "#ffea00";
  if (c === "g" || c === "G") return "#00e676";
  if (c === "u") return "#ff9100";
  return "#9e9e9e";  // off, blinking or unknown
}

// A city route's junction shapes, lane lines and stop lines (hiril/console/city_view.py), world metres;
// returns what was drawn: {junctions, lane_lines, stops: [{key, state, colour}]}.
function drawCity(ctx, city, signals) {
  const poly = (pts) => { ctx.beginPath(); pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1]))); };
  for (const j of city.junctions) {
    poly(j.polygon); ctx.closePath(); ctx.fillStyle = "#4b4b4b"; ctx.fill();
    ctx.lineWidth = 0.12; ctx.strokeStyle = "#9e9e9e"; ctx.stroke();
  }
  ctx.setLineDash([1.5, 1.5]); ctx.strokeStyle = "#eee"; ctx.lineWidth = 0.12;
  for (const l of city.lane_lines) { poly(l); ctx.stroke(); }
  ctx.setLineDash([]);
  const stops = [];
  for (const st of city.stops) {
    const state = signals ? signals[st.key] : undefined, colour = signalColour(state);
    ctx.strokeStyle = colour; ctx.lineWidth = 0.5; poly(st.line); ctx.stroke();
    const [a, b] = st.line;  // the signal head: a dot beyond the stop line's left end
    ctx.fillStyle = colour; ctx.beginPath(); ctx.arc(b[0] + 0.3 * (b[0] - a[0]), b[1] + 0.3 * (b[1] - a[1]), 0.6, 0, 2 * Math.PI);
    ctx.fill();
    stops.push({ key: st.key, state: state === undefined ? null : state, colour });
  }
  return { junctions: city.junctions.length, lane_lines: city.lane_lines.length, stops };
}

function drawScene(ctx, scene, road, opts) {
  const W = ctx.canvas.width, H = ctx.canvas.height, px = (opts && opts.pxPerM) || PX_PER_M;
  let drawn = null;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#3a5a3a";
  ctx.fillRect(0, 0, W, H);
  if (!scene || !road) {
    ctx.fillStyle = "#ddd"; ctx.font = W < 300 ? "11px sans-serif" : "18px sans-serif";
    ctx.fillText(opts && opts.waiting ? opts.waiting : "waiting for a scene...", W < 300 ? 6 : 20, W < 300 ? 16 : 30);
    return null;
  }
  const ego = scene.ego;
  // world -> canvas: translate ego to (W/2, 0.65 H), rotate so the ego heading points up, y up.
  ctx.translate(W / 2, H * 0.65);
  ctx.scale(px, -px);
  ctx.rotate(Math.PI / 2 - ego.heading);
  ctx.translate(-ego.x, -ego.y);
  const poly = (pts) => { ctx.beginPath(); pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1]))); };
  // road surface
  poly(road.left_edge.concat([...road.right_edge].reverse()));
  ctx.closePath(); ctx.fillStyle = "#555"; ctx.fill();
  ctx.lineWidth = 0.15; ctx.strokeStyle = "#fff";
  poly(road.left_edge); ctx.stroke(); poly(road.right_edge); ctx.stroke();
  // lane separators: midway between neighbouring lane centres, dashed (a city route: its own layer)
  const city = opts && opts.city;
  if (city) drawn = drawCity(ctx, city, opts.signals);
  ctx.setLineDash([1.5, 1.5]); ctx.strokeStyle = "#eee"; ctx.lineWidth = 0.12;
  for (let i = 0; !city && i + 1 < road.lane_centres.length; i++) {
    const a = road.lane_centres[i], b = road.lane_centres[i + 1], n = Math.min(a.length, b.length);
    const mid = [];
    for (let k = 0; k < n; k++) mid.push([(a[k][0] + b[k][0]) / 2, (a[k][1] + b[k][1]) / 2]);
    poly(mid); ctx.stroke();
  }
  ctx.setLineDash([]);
  if (road.goal_line && road.goal_line.length === 2) {
    ctx.strokeStyle = "#ffd54f"; ctx.lineWidth = 0.5; poly(road.goal_line); ctx.stroke();
  }
  const box = (v, fill) => {
    ctx.save(); ctx.translate(v.x, v.y); ctx.rotate(v.heading);
    ctx.fillStyle = fill; ctx.fillRect(-v.length / 2, -v.width / 2, v.length, v.width);
    ctx.fillStyle = "rgba(255,255,255,.7)"; ctx.fillRect(v.length / 2 - 0.6, -v.width / 2, 0.6, v.width);
    ctx.restore();
  };
  const colours = { truck: "#8d6e63", bus: "#7e57c2", motorcycle: "#26c6da" };
  for (const o of scene.others) box(o, colours[o.vclass] || "#42a5f5");
  box(ego, opts && opts.driving ? "#ff5252" : "#ffb300");
  if (opts && opts.predicted) drawControls(ctx, ego, opts.predicted);
  const intention = opts && opts.intention;
  if (intention) drawIntention(ctx, intention);  // on top: it starts at the ego's centre
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  if (intention) drawLegend(ctx, intention);
  return drawn;
}

// The predicted ego's controls, on its box: front wheels at the commanded steering angle, brake lights
// while it brakes (the first frames after a key show these before the pose has moved far).
function drawControls(ctx, ego, p) {
  ctx.save(); ctx.translate(ego.x, ego.y); ctx.rotate(ego.heading);
  const fx = (ego.length / 2) * 0.62, wy = ego.width / 2 - 0.15;
  ctx.fillStyle = "#111";
  for (const y of [-wy, wy]) {
    ctx.save(); ctx.translate(fx, y); ctx.rotate(p.steer || 0); ctx.fillRect(-0.4, -0.12, 0.8, 0.24); ctx.restore();
  }
  if (p.braking) { ctx.fillStyle = "#ff1744"; ctx.fillRect(-ego.length / 2, -ego.width / 2, 0.35, ego.width); }
  ctx.restore();
}

// DU at every path point: linear between the scored points (du_at), the last one held after them.
function duAlong(intention) {
  const n = intention.path.length, at = intention.du_at, du = intention.du, out = new Array(n);
  for (let i = 0; i < n; i++) {
    let j = 0;
    while (j + 1 < at.length && at[j + 1] <= i) j++;
    if (j + 1 < at.length) {
      const u = (i - at[j]) / (at[j + 1] - at[j]);
      out[i] = du[j] + (du[j + 1] - du[j]) * u;
    } else out[i] = du[j];
  }
  return out;
}

// Colour of a DU value: green (0) to yellow (just under tau), red from tau on (a takeover).
function duColour(du, tau) {
  if (!(tau > 0)) return du > tau ? "#e53935" : "#4caf50";
  if (du > tau) return "#e53935";
  const u = Math.max(0, du / tau);
  const mix = (a, b) => Math.round(a + (b - a) * u);
  return `rgb(${mix(76, 255)}, ${mix(175, 235)}, ${mix(80, 59)})`;
}

// The policy's path ahead (world coordinates, drawn under the current transform), one segment per point.
function drawIntention(ctx, intention) {
  const p = intention.path, d = duAlong(intention);
  ctx.save();
  ctx.lineCap = "round";
  ctx.strokeStyle = "rgba(0,0,0,.75)"; ctx.lineWidth = 0.9;  // a dark rim: readable on the road and the ego
  ctx.beginPath(); p.forEach((q, i) => (i ? ctx.lineTo(q[0], q[1]) : ctx.moveTo(q[0], q[1]))); ctx.stroke();
  ctx.lineWidth = 0.5;
  for (let i = 0; i + 1 < p.length; i++) {
    ctx.strokeStyle = duColour(0.5 * (d[i] + d[i + 1]), intention.tau);
    ctx.beginPath(); ctx.moveTo(p[i][0], p[i][1]); ctx.lineTo(p[i + 1][0], p[i + 1][1]); ctx.stroke();
  }
  for (let i = 0; i < p.length; i += 10) {  // a dot every second
    ctx.fillStyle = "#fff"; ctx.beginPath(); ctx.arc(p[i][0], p[i][1], 0.3, 0, 2 * Math.PI); ctx.fill();
  }
  ctx.restore();
}

// Legend (canvas pixels, bottom left): the colour scale with tau as the switch point.
function drawLegend(ctx, intention) {
  const H = ctx.canvas.height, x = 10, y = H - 52, w = 150;
  ctx.fillStyle = "rgba(0,0,0,.55)"; ctx.fillRect(x - 6, y - 18, w + 150, 62);
  ctx.font = "12px sans-serif"; ctx.fillStyle = "#fff";
  const secs = ((intention.path.length - 1) * intention.dt).toFixed(1);
  ctx.fillText(`policy's path, next ${secs} s` + (intention.end !== "horizon" ? ` (ends: ${intention.end})` : ""), x, y - 4);
  for (let i = 0; i < w; i++) { ctx.fillStyle = duColour((i / w) * (intention.tau || 1), intention.tau || 1); ctx.fillRect(x + i, y, 1, 10); }
  ctx.fillStyle = "#e53935"; ctx.fillRect(x + w, y, 40, 10);
  ctx.fillStyle = "#fff"; ctx.fillRect(x + w - 1, y - 3, 2, 16);
  ctx.fillText("DU 0", x, y + 24); ctx.fillText(`tau ${Number(intention.tau).toFixed(3)}`, x + w - 30, y + 24);
  ctx.fillText("takeover", x + w + 44, y + 9);
  ctx.fillStyle = "#bbb";
  ctx.fillText("others at constant speed along their lanes", x, y + 38);
}

// Sparkline of [{t (ms), du}] over the last windowMs, tau as a dashed line; y scale max(2 tau, max DU).
function drawSparkline(ctx, samples, tau, nowMs, windowMs) {
  const W = ctx.canvas.width, H = ctx.canvas.height;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#1d2024"; ctx.fillRect(0, 0, W, H);
  const recent = samples.filter((s) => nowMs - s.t <= windowMs);
  const top = Math.max(2 * (tau || 0), ...recent.map((s) => s.du), 1e-6) * 1.05;
  const yOf = (du) => H - 2 - (H - 4) * Math.min(1, du / top);
  if (tau != null && tau >= 0) {
    ctx.strokeStyle = "#fff"; ctx.setLineDash([3, 3]); ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(0, yOf(tau)); ctx.lineTo(W, yOf(tau)); ctx.stroke(); ctx.setLineDash([]);
  }
  ctx.lineWidth = 1.5;
  for (let i = 0; i + 1 < recent.length; i++) {
    const a = recent[i], b = recent[i + 1];
    ctx.strokeStyle = duColour(Math.max(a.du, b.du), tau);
    ctx.beginPath();
    ctx.moveTo(W - (W * (nowMs - a.t)) / windowMs, yOf(a.du)); ctx.lineTo(W - (W * (nowMs - b.t)) / windowMs, yOf(b.du));
    ctx.stroke();
  }
  return recent.length;
}

if (typeof window !== "undefined") {
  window.hirilDraw = { drawScene, interpolate, duAlong, duColour, drawSparkline, signalColour, PX_PER_M };
}
