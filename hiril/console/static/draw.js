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

function drawScene(ctx, scene, road, opts) {
  const W = ctx.canvas.width, H = ctx.canvas.height;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#3a5a3a";
  ctx.fillRect(0, 0, W, H);
  if (!scene || !road) {
    ctx.fillStyle = "#ddd"; ctx.font = "18px sans-serif";
    ctx.fillText(opts && opts.waiting ? opts.waiting : "waiting for a scene...", 20, 30);
    return;
  }
  const ego = scene.ego;
  // world -> canvas: translate ego to (W/2, 0.65 H), rotate so the ego heading points up, y up.
  ctx.translate(W / 2, H * 0.65);
  ctx.scale(PX_PER_M, -PX_PER_M);
  ctx.rotate(Math.PI / 2 - ego.heading);
  ctx.translate(-ego.x, -ego.y);
  const poly = (pts) => { ctx.beginPath(); pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1]))); };
  // road surface
  poly(road.left_edge.concat([...road.right_edge].reverse()));
  ctx.closePath(); ctx.fillStyle = "#555"; ctx.fill();
  ctx.lineWidth = 0.15; ctx.strokeStyle = "#fff";
  poly(road.left_edge); ctx.stroke(); poly(road.right_edge); ctx.stroke();
  // lane separators: midway between neighbouring lane centres, dashed
  ctx.setLineDash([1.5, 1.5]); ctx.strokeStyle = "#eee"; ctx.lineWidth = 0.12;
  for (let i = 0; i + 1 < road.lane_centres.length; i++) {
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
}

if (typeof window !== "undefined") window.hirilDraw = { drawScene, interpolate, PX_PER_M };
