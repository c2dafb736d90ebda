// Review page: a run's takeovers (hiril/console/review.py) played back on the console's canvas (draw.js)
// with a timeline: DU over the episode, a_RL vs a_H, the intended path of each step.
"use strict";

const $ = (id) => document.getElementById(id);
const D = window.hirilDraw;
const R = window.hirilReview = {  // page state, read by the browser test
  runs: [], run: "", takeovers: [], tau: null, ep: null, takeover: null, step: 0, playing: false,
  drawn: null, draws: 0, messages: [], error: "",
};
const HZ = 10, LEAD = 20, TAIL = 20;  // play from 2 s before a takeover to 2 s after it
let timer = null;

function say(text) {
  R.messages.push(text);
  const m = $("messages"), d = document.createElement("div"); d.textContent = text; m.prepend(d);
}

async function getJSON(url) {
  const r = await fetch(url);
  if (!r.ok) { const t = await r.text(); throw new Error(`${r.status}: ${t}`); }
  return r.json();
}

const f3 = (x) => (x == null ? "-" : Number(x).toFixed(3));
const pair = (a) => (a ? `[${a.map((v) => v.toFixed(2)).join(", ")}]` : "-");

async function loadRun(name) {
  R.run = name; R.ep = null;
  const d = await getJSON("/review/takeovers.json?run=" + encodeURIComponent(name));
  R.takeovers = d.takeovers; R.tau = d.tau;
  const c = d.config;
  $("run-info").textContent = `${c.algo} on scenario ${c.scenario}, seed ${c.seed}, ${c.runtime || "embedded"}; ` +
    `${d.episodes} episodes, ${d.takeovers.length} takeovers; tau ${d.tau == null ? "unknown" : f3(d.tau)}`;
  const tb = $("takeovers").querySelector("tbody"); tb.innerHTML = "";
  for (const t of d.takeovers) {
    const tr = document.createElement("tr"); tr.dataset.id = t.id;
    const who = t.source === "human" ? (t.station || "human") : t.source;
    for (const v of [t.id, who, t.worker || "(embedded)", t.episode, `${t.start}-${t.start + t.steps - 1}`,
      f3(t.du_trigger), t.outcome.replace("_", " ")]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    tr.addEventListener("click", () => playTakeover(t));
    tb.appendChild(tr);
  }
}

async function playTakeover(t) {
  stop();
  R.takeover = t;
  for (const tr of $("takeovers").querySelectorAll("tbody tr")) tr.className = Number(tr.dataset.id) === t.id ? "on" : "";
  const key = `${t.worker}/${t.episode}`;
  if (!R.ep || R.ep.key !== key) {
    say(`replaying episode ${t.episode} of ${t.worker || "the embedded worker"}...`);
    const e = await getJSON(`/review/episode.json?run=${encodeURIComponent(R.run)}&worker=${encodeURIComponent(t.worker)}` +
                            `&episode=${t.episode}`);
    e.key = key; R.ep = e;
    const rp = e.replay;
    $("replay").textContent = rp.exact ? `exact replay (${rp.checked} steps checked, seed ${e.seed})`
      : `replay differs from the log at ${rp.mismatches.length} steps (first: step ${rp.mismatches[0].step}, ` +
        `${rp.mismatches[0].what.join(", ")})`;
    $("intention-note").textContent = e.intention_from ? `intended path: the policy of ${e.intention_from} (the run's last weights)`
      : "no intended path (no checkpoint)";
    $("seek").max = e.frames.length; $("steps").textContent = e.frames.length;
    say(`episode ${t.episode} replayed: ${rp.exact ? "exactly as logged" : "it differs from the log"}`);
  }
  R.step = Math.max(0, t.start - LEAD);
  $("seek").disabled = $("play").disabled = false;
  show(); play();
}

function stop() { if (timer) clearInterval(timer); timer = null; R.playing = false; $("play").textContent = "Play"; }

function play() {
  if (!R.ep) return;
  stop();
  const end = R.takeover ? Math.min(R.ep.frames.length, R.takeover.start + R.takeover.steps + TAIL) : R.ep.frames.length;
  if (R.step >= end) R.step = Math.max(0, (R.takeover ? R.takeover.start : 0) - LEAD);
  R.playing = true; $("play").textContent = "Pause";
  timer = setInterval(() => {
    if (R.step >= end) { stop(); return; }
    R.step += 1; show();
  }, 1000 / HZ);
}

// State s_step (scene index step) with the step's logged labels (frame step; the last state has none).
function show() {
  const e = R.ep, k = Math.min(R.step, e.scenes.length - 1), fr = e.frames[Math.min(k, e.frames.length - 1)];
  const scene = e.scenes[k], at = k < e.frames.length ? fr : null;
  const it = at && at.intention ? { ...at.intention, tau: e.tau == null ? at.intention.tau : e.tau } : null;
  D.drawScene($("view").getContext("2d"), scene, e.road, { driving: !!(at && at.delta), intention: it });
  R.draws += 1;
  R.drawn = { step: k, ego: { x: scene.ego.x, y: scene.ego.y }, source: at ? at.source : null, intention: !!it };
  $("seek").value = k; $("step").textContent = k;
  const badge = $("who"); badge.hidden = !at;
  if (at) {
    badge.className = "badge " + at.source;
    badge.textContent = at.source === "human" ? `TAKEOVER: ${at.station || "human"} drives` : at.source === "fallback"
      ? "fallback brakes" : "policy drives";
    $("src").textContent = at.source; $("station").textContent = at.station || "-"; $("wv").textContent = at.weight_version;
    $("du-now").textContent = f3(at.du); $("tau").textContent = f3(e.tau);
    $("a-rl").textContent = pair(at.a_rl); $("a-h").textContent = pair(at.a_h); $("a").textContent = pair(at.action);
  }
  drawTimeline(k);
}

function drawTimeline(k) {
  const e = R.ep, n = e.frames.length, t = R.takeover;
  const du = $("du").getContext("2d"), W = du.canvas.width, H = du.canvas.height;
  const xOf = (i) => (W * i) / Math.max(n, 1);
  du.fillStyle = "#1d2024"; du.fillRect(0, 0, W, H);
  if (t) { du.fillStyle = "rgba(229,57,53,.25)"; du.fillRect(xOf(t.start), 0, xOf(t.start + t.steps) - xOf(t.start), H); }
  du.fillStyle = "#ffa726";
  e.frames.forEach((f, i) => { if (f.delta) du.fillRect(xOf(i), H - 3, Math.max(1, xOf(1)), 3); });
  const top = Math.max(2 * (e.tau || 0), ...e.frames.map((f) => f.du), 1e-6) * 1.05;
  const yOf = (v) => H - 6 - (H - 10) * Math.min(1, v / top);
  if (e.tau != null) {
    du.strokeStyle = "#fff"; du.setLineDash([3, 3]); du.beginPath(); du.moveTo(0, yOf(e.tau)); du.lineTo(W, yOf(e.tau));
    du.stroke(); du.setLineDash([]);
  }
  du.lineWidth = 1.5;
  for (let i = 0; i + 1 < n; i++) {
    du.strokeStyle = D.duColour(Math.max(e.frames[i].du, e.frames[i + 1].du), e.tau);
    du.beginPath(); du.moveTo(xOf(i), yOf(e.frames[i].du)); du.lineTo(xOf(i + 1), yOf(e.frames[i + 1].du)); du.stroke();
  }
  du.strokeStyle = "#fff"; du.lineWidth = 2; du.beginPath(); du.moveTo(xOf(k), 0); du.lineTo(xOf(k), H); du.stroke();
  const ac = $("act").getContext("2d"), AH = ac.canvas.height, half = AH / 2;
  ac.fillStyle = "#1d2024"; ac.fillRect(0, 0, W, AH);
  for (const [j, y0] of [[0, 0], [1, half]]) {  // steer in the top half, accel in the bottom, each in [-1, 1]
    const yv = (v) => y0 + half / 2 - (half / 2 - 3) * v;
    ac.strokeStyle = "#444"; ac.lineWidth = 1; ac.beginPath(); ac.moveTo(0, yv(0)); ac.lineTo(W, yv(0)); ac.stroke();
    for (const [key, colour] of [["a_rl", "#42a5f5"], ["a_h", "#ffa726"]]) {
      ac.strokeStyle = colour; ac.lineWidth = 1.5; ac.beginPath();
      let on = false;
      e.frames.forEach((f, i) => {
        const a = f[key];
        if (!a) { on = false; return; }
        if (on) ac.lineTo(xOf(i), yv(a[j])); else ac.moveTo(xOf(i), yv(a[j]));
        on = true;
      });
      ac.stroke();
    }
  }
  ac.strokeStyle = "#fff"; ac.lineWidth = 2; ac.beginPath(); ac.moveTo(xOf(k), 0); ac.lineTo(xOf(k), AH); ac.stroke();
}

$("play").addEventListener("click", () => (R.playing ? stop() : play()));
$("seek").addEventListener("input", (ev) => { stop(); R.step = Number(ev.target.value); show(); });
$("du").addEventListener("click", (ev) => {
  if (!R.ep) return;
  stop(); R.step = Math.round((ev.offsetX / ev.target.width) * R.ep.frames.length); show();
});
$("run").addEventListener("change", (ev) => loadRun(ev.target.value).catch(fail));

function fail(err) { R.error = String(err); say("error: " + err); }

(async () => {
  D.drawScene($("view").getContext("2d"), null, null, { waiting: "pick a takeover" });
  const d = await getJSON("/review/runs.json");
  R.runs = d.runs;
  const want = new URLSearchParams(location.search).get("run");
  for (const name of d.runs) { const o = document.createElement("option"); o.value = o.textContent = name; $("run").appendChild(o); }
  if (!d.runs.length) { say("no runs with a transitions.log here"); return; }
  const name = d.runs.includes(want) ? want : d.runs[0];
  $("run").value = name;
  await loadRun(name);
})().catch(fail);
