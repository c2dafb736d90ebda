// The console page: login, WebSocket to hiril.console, live view, takeover alert, input at 50 Hz.
"use strict";

const $ = (id) => document.getElementById(id);
const I = window.hirilInput, D = window.hirilDraw, P = window.hirilPredict;
const S = window.hiril = {  // page state, read by the browser tests
  station: "", operator: "", state: "connecting", lease: null, road: null, roadKey: "",
  prev: null, cur: null, curAt: 0, du: null, tau: null, fps: 0, frames: 0, beeps: 0, alerts: 0,
  sent: 0, keyTimes: [], last: { steer: 0, accel: 0, active: false }, messages: [],
  intention: null, intentions: 0, drawn: null, duHist: [], duWorker: "", workload: null,
  auth: "", loginStatus: 0, closeCode: 0,
  // prediction (predict.js) of the held ego; responses: per key press, the first frame drawn with it
  pred: new P.Predictor(), vehicle: null, dt: 0.1, city: null, signals: null, scenes: 0, curT: 0,
  predicting: false, responses: [], pendingKeys: [], drawnCity: null,
  roads: {}, grid: {}, thumbs: 0, requests: {}, alertText: "",
};
const SPARK_MS = 10000;  // the DU sparkline shows the last 10 s
const held = new Set();
let ws = null;

function say(text) {
  S.messages.push(text);
  const m = $("messages"); const d = document.createElement("div");
  d.textContent = new Date().toLocaleTimeString() + " " + text; m.prepend(d);
  while (m.childNodes.length > 30) m.removeChild(m.lastChild);
}

// Why the gate asks for a human (TakeoverRequest.reason, hiril.gate.decision.TAKEOVER_REASONS).
function why(reason, du, tau) {
  const d = du == null ? "-" : du.toFixed(3), t = tau == null ? "-" : tau.toFixed(3);
  if (reason === "lookahead") return `the policy's path ahead ends in a collision; DU ${d}, tau ${t}`;
  if (reason === "monitor") return "the operator's danger rule";
  return `DU ${d} > tau ${t}`;
}

function beep() {  // the alert's three tones (input.js)
  try { I.playTones(); S.beeps += 1; } catch (e) { say("sound failed: " + e); }
}

function setState(state, text) {
  S.state = state;
  const el = $("state"); el.dataset.state = state; el.textContent = text;
  $("alert").hidden = state !== "leased";
  $("handback").disabled = state !== "leased";
}

function send(msg) { if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify(msg)); return true; } return false; }

function currentInput() {
  const now = I.pollInput(held);
  $("pad").textContent = now.pad;
  return now.action;
}

function sendInput(tMs, tPage) {
  const a = currentInput();
  S.last = a;
  S.pred.input(tPage == null ? performance.now() : tPage, a);  // the ego's command from now on
  $("in-steer").textContent = a.steer.toFixed(2); $("in-accel").textContent = a.accel.toFixed(2);
  $("in-active").textContent = a.active ? "HELD" : "released";
  if (send({ t: "input", steer: a.steer, accel: a.accel, active: a.active, t_ms: tMs || Date.now() })) S.sent += 1;
}

function onMessage(m) {
  switch (m.t) {
    case "welcome":
      S.station = m.station; S.operator = m.operator;
      $("station").textContent = m.station; $("opname").textContent = m.operator;
      $("login").hidden = true; $("main").hidden = false; setState("free", "free: waiting for a takeover");
      break;
    case "error":
      if (m.fatal) { $("login-error").textContent = m.message; $("login").hidden = false; $("main").hidden = true; }
      say("error: " + m.message);
      break;
    case "lease":
      if (m.event === "grant") {
        S.lease = { worker: m.worker, epoch: m.epoch }; S.alerts += 1;
        S.alertText = "TAKEOVER: " + m.worker + " needs you" + (m.reason === "lookahead" ? ": collision ahead" : "");
        $("alert").textContent = S.alertText;
        setState("leased", "TAKEOVER: you drive " + m.worker); beep(); renderGrid();
        say(`takeover granted: ${m.worker} epoch ${m.epoch} (${why(m.reason, m.du, S.tau)})`);
      } else if (m.event === "revoke" || m.event === "preempted") {
        if (S.lease && S.lease.worker === m.worker) { S.lease = null; S.pred.reset(); }
        setState("free", "free (last lease ended: " + (m.reason || "preempted") + ")");
        say(`lease on ${m.worker} ended: ${m.reason || "preempted by " + m.to}`);
      }
      break;
    case "request":
      S.tau = m.tau; say(`takeover requested: ${m.worker} (${why(m.reason, m.du, m.tau)})`);
      S.requests[m.worker] = { du: m.du, tau: m.tau, reason: m.reason, at: performance.now() }; renderQueue();
      break;
    case "roster": {
      const tb = $("roster").querySelector("tbody"); tb.innerHTML = "";
      for (const s of m.stations) {
        const tr = document.createElement("tr"); if (s.station === m.me) tr.className = "me";
        tr.dataset.station = s.station; tr.dataset.worker = s.worker;
        for (const v of [s.station, s.operator, s.kind + (s.ready ? "" : " (not ready)"), s.worker || "-"]) {
          const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
        }
        tb.appendChild(tr);
      }
      S.roster = m; if (m.tau != null) { S.tau = m.tau; gauge(); }
      $("pending").textContent = m.pending.join(", ") || "-"; $("fallback").textContent = m.fallback.join(", ") || "-";
      const mine = S.lease && S.lease.worker;
      const taken = m.stations.filter((s) => s.worker && s.station !== m.me).map((s) => `${s.worker} by ${s.operator}`);
      if (!mine && taken.length) setState("watching", "taken: " + taken.join(", "));
      else if (!mine && S.state === "watching") setState("free", "free: waiting for a takeover");
      for (const w of Object.keys(S.grid)) if (!m.workers.includes(w)) delete S.grid[w];
      for (const w of m.workers) S.grid[w] = S.grid[w] || { worker: w, scene: null, du: null, episode: -1, frames: 0 };
      renderGrid(); renderQueue();
      break;
    }
    case "grid_road":  // a grid thumbnail's road (as a road message), not the view's
    case "road":  // v2: + vehicle, dt (the prediction), city (a city route's layer, or null)
      for (const k of Object.keys(S.roads)) if (k.startsWith(m.worker + "/") && k !== m.worker + "/" + m.episode) delete S.roads[k];
      S.roads[m.worker + "/" + m.episode] = m;
      if (m.t === "grid_road") break;
      S.road = m.road; S.roadKey = m.worker + "/" + m.episode; S.prev = null; S.cur = null;
      S.vehicle = m.vehicle || null; S.dt = m.dt || 0.1; S.city = m.city || null; S.signals = null;
      break;
    case "thumb": {
      const g = S.grid[m.worker] = S.grid[m.worker] || { worker: m.worker, frames: 0 };
      Object.assign(g, { scene: m.scene, du: m.du, tau: m.tau, episode: m.episode, signals: m.signals }); S.thumbs += 1;
      drawThumb(g);
      break;
    }
    case "scene":
      if (S.roadKey !== m.worker + "/" + m.episode) break;
      S.prev = S.cur; S.cur = m.scene; S.curAt = performance.now(); S.du = m.du; if (m.tau != null) S.tau = m.tau;
      S.signals = m.signals || null; S.scenes += 1;
      S.curT = S.pred.stateTime(m.t_ns, S.curAt);  // when the worker published it, on this page's clock
      if (S.lease && S.lease.worker === m.worker && S.vehicle) {
        S.pred.state(m.scene.ego, S.curT, m.worker + "/" + m.episode, S.vehicle, S.dt, m.scene.step);
      }
      if (S.grid[m.worker]) Object.assign(S.grid[m.worker], { du: m.du });
      if (S.duWorker !== m.worker) { S.duHist = []; S.duWorker = m.worker; }
      if (m.du != null) { S.duHist.push({ t: S.curAt, du: m.du }); spark(); }
      $("worker").textContent = m.worker + " step " + m.scene.step;
      $("speed").textContent = m.scene.ego.speed.toFixed(1); $("lat").textContent = m.scene.ego.lateral_offset.toFixed(2);
      gauge();
      break;
    case "intention":
      S.intention = m; S.intentions += 1;
      break;
    case "workload": {  // per station: alerts (answered), reaction p50, seconds in control, share without a
      // collision, seconds in control per percentage point of rolling success gained (docs/console.md)
      S.workload = m;
      const tb = $("workload").querySelector("tbody"); tb.innerHTML = "";
      const f = (x, d, unit) => (x == null ? "-" : x.toFixed(d) + (unit || ""));
      for (const [sid, w] of Object.entries(m.stations)) {
        const tr = document.createElement("tr"); if (sid === S.station) tr.className = "me"; tr.dataset.station = sid;
        for (const v of [sid, `${w.takeovers} (${w.answered})`, f(w.reaction_s_p50, 2, " s"), f(w.held_s, 1, " s"),
          w.collision_free == null ? "-" : (100 * w.collision_free).toFixed(0) + "% of " + w.judged,
          f(w.effort_s_per_pp, 1)]) {
          const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
        }
        tb.appendChild(tr);
      }
      $("succ-roll").textContent = m.success_rolling == null ? "-" : (100 * m.success_rolling).toFixed(0) + "%";
      break;
    }
    case "stats": {
      const p = m.progress, pct = (x) => (100 * x).toFixed(0) + "%";
      $("takeovers").textContent = m.takeovers; $("seconds").textContent = m.seconds_in_control.toFixed(1);
      $("hsteps").textContent = m.human_steps; $("episode").textContent = p.episode; $("episodes").textContent = p.episodes;
      $("success").textContent = pct(p.success_rate); $("collision").textContent = pct(p.collision_rate);
      $("intervention").textContent = pct(p.episode_intervention_rate); $("step-int").textContent = pct(p.step_intervention_rate);
      S.stats = m;
      break;
    }
  }
}

function gauge() {  // DU bar on a scale of 2 x tau (or 2 x DU when tau is unknown); tau marked
  const du = S.du, tau = S.tau;
  $("du").textContent = du == null ? "-" : du.toFixed(4); $("tau").textContent = tau == null ? "-" : tau.toFixed(4);
  const top = Math.max(2 * (tau || 0), 1.25 * (du || 0), 1e-6);
  $("gauge-fill").style.width = Math.min(100, (100 * (du || 0)) / top) + "%";
  $("gauge-fill").className = tau != null && du > tau ? "over" : "";
  $("gauge-tau").style.left = tau == null ? "50%" : Math.min(100, (100 * tau) / top) + "%";
}

function spark() {  // DU of the watched worker over the last 10 s, tau dashed
  const now = performance.now();
  while (S.duHist.length && now - S.duHist[0].t > SPARK_MS) S.duHist.shift();
  D.drawSparkline($("spark").getContext("2d"), S.duHist, S.tau, now, SPARK_MS);
}

// The intention to draw with the current scene: same worker and episode, rolled from this step or
// one or two steps before or after it (a scene and its intention arrive a few ms apart).
function matchedIntention() {
  const it = S.intention, cur = S.cur;
  if (!it || !cur || S.roadKey !== it.worker + "/" + it.episode || Math.abs(it.step - cur.step) > 2) return null;
  return it;
}

// The scene to draw now. Held: the ego predicted with this page's input (predict.js), the others carried
// on at their speed along their heading from the state's time (at most 0.3 s: the ego and the others at
// the same moment). Otherwise: interpolated between the last two scenes (one step behind).
function sceneNow(t, now) {
  const held = S.lease && S.cur && S.roadKey.split("/")[0] === S.lease.worker;
  const e = held ? S.pred.frame(t) : null;
  S.predicting = false;
  if (!e || S.pred.key !== S.roadKey) {
    const u = S.cur && S.cur.t != null ? Math.min(1, (now - S.curAt) / 100) : 1;
    return D.interpolate(S.prev, S.cur, u);
  }
  S.predicting = true;
  const ahead = Math.min(0.3, Math.max(0, (t - S.curT) / 1000));
  const others = S.cur.others.map((o) => ({ ...o, x: o.x + o.speed * ahead * Math.cos(o.heading),
                                             y: o.y + o.speed * ahead * Math.sin(o.heading) }));
  const last = S.pred.cmds[S.pred.cmds.length - 1];
  S.predicted = { steer: e.steer, braking: !!last && last.accel < 0, speed: e.speed };
  return { ...S.cur, ego: { ...S.cur.ego, x: e.x, y: e.y, heading: e.heading, speed: e.speed, steer: e.steer },
           others };
}

function frame(now) {
  const ctx = $("view").getContext("2d");
  const t = performance.now();
  const scene = sceneNow(t, now);
  const it = matchedIntention();
  if (it) {  // what was drawn last, for the browser test
    S.drawn = { frames: (S.drawn ? S.drawn.frames : 0) + 1, worker: it.worker, episode: it.episode, step: it.step,
                points: it.path.length, first: it.path[0], last: it.path[it.path.length - 1], du: it.du, tau: it.tau };
  }
  const drawn = D.drawScene(ctx, scene, S.road, { driving: S.state === "leased", intention: it, city: S.city,
                                                 signals: S.signals, predicted: S.predicting ? S.predicted : null });
  if (S.city && drawn) S.drawnCity = { ...drawn, worker: S.roadKey, frames: (S.drawnCity ? S.drawnCity.frames : 0) + 1 };
  if (S.predicting) {
    $("speed").textContent = scene.ego.speed.toFixed(1);
    const painted = performance.now();  // the frame that shows the ego with these keys (the benchmark reads it)
    while (S.pendingKeys.length && S.pendingKeys[0].t <= t) {
      const k = S.pendingKeys.shift(), pr = S.pred;  // and the pose the ego would have without this key
      const raw = pr.raw(t), cmds = pr.cmds;
      pr.cmds = cmds.filter((c) => c.t < k.t); const without = pr.raw(t); pr.cmds = cmds;
      S.responses.push({ code: k.code, key_ms: k.t_ms, frame_ms: performance.timeOrigin + painted,
                         states_between: S.scenes - k.scenes, steer: scene.ego.steer,
                         pose: { x: scene.ego.x, y: scene.ego.y, heading: scene.ego.heading,
                                 moved_m: Math.hypot(raw.x - without.x, raw.y - without.y),
                                 heading_gain: P.wrap(raw.heading - without.heading) } });
      if (S.responses.length > 500) S.responses.shift();
    }
  } else S.pendingKeys = [];
  S.frames += 1;
  requestAnimationFrame(frame);
}
setInterval(() => { S.fps = S.frames; S.frames = 0; $("fps").textContent = S.fps; }, 1000);

// The grid: a thumbnail of every live worker (the bridge's ``thumb`` messages), its DU and who drives it;
// click one to show it in the view. Pending workers (waiting for a human) are marked.
function workerStatus(w) {
  const r = S.roster;
  if (S.lease && S.lease.worker === w) return { text: "you drive", cls: "mine" };
  const st = r && r.stations.find((s) => s.worker === w);
  if (st) return { text: "held by " + st.operator, cls: "taken" };
  if (r && r.pending.includes(w)) return { text: "needs a human", cls: "pending" };
  if (r && r.fallback.includes(w)) return { text: "fallback (braking)", cls: "pending" };
  return { text: "policy", cls: "" };
}

function renderGrid() {
  const box = $("grid");
  for (const el of [...box.children]) if (!S.grid[el.dataset.worker]) el.remove();
  for (const w of Object.keys(S.grid).sort()) {
    let el = box.querySelector(`[data-worker="${CSS.escape(w)}"]`);
    if (!el) {
      el = document.createElement("div"); el.className = "cell"; el.dataset.worker = w;
      el.innerHTML = '<canvas width="150" height="150"></canvas><div class="label"></div>';
      el.addEventListener("click", () => { send({ t: "watch", worker: w }); say("watching " + w); });
      box.appendChild(el);
    }
    const g = S.grid[w], st = workerStatus(w);
    el.className = "cell " + st.cls + (S.roadKey.startsWith(w + "/") ? " shown" : "");
    el.querySelector(".label").textContent = `${w} DU ${g.du == null ? "-" : g.du.toFixed(3)} ${st.text}`;
  }
}

function drawThumb(g) {
  renderGrid();
  const el = $("grid").querySelector(`[data-worker="${CSS.escape(g.worker)}"]`);
  const road = S.roads[g.worker + "/" + g.episode];
  if (!el || !road) return;
  D.drawScene(el.querySelector("canvas").getContext("2d"), g.scene, road.road,
              { pxPerM: 2.5, city: road.city, signals: g.signals, driving: S.lease && S.lease.worker === g.worker });
  g.frames += 1;
}

// The pending takeover queue (the gate's roster: waiting for a station, then driven by the fallback), with
// DU at the request; a banner names the worker that needs a human while this page holds nothing.
function renderQueue() {
  const r = S.roster, tb = $("queue").querySelector("tbody"); tb.innerHTML = "";
  const need = r ? [...new Set(r.pending.concat(r.fallback))] : [];  // (a fallback worker is still pending)
  const rows = need.map((w) => [w, r.fallback.includes(w) ? "fallback" : "waiting"]);
  for (const [w, what] of rows) {
    const q = S.requests[w], tr = document.createElement("tr"); tr.dataset.worker = w;
    const asked = q ? q.du.toFixed(3) + (q.reason === "lookahead" ? " (collision ahead)" : "") : "-";
    for (const v of [w, what, asked, q ? ((performance.now() - q.at) / 1000).toFixed(1) + " s" : "-"]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
  const el = $("needs");
  el.hidden = !!S.lease || !need.length;
  el.textContent = need.length ? "needs a human: " + need.join(", ") : "";
}

function openSocket(hello) {
  I.unlockTones();
  ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.onopen = () => ws.send(JSON.stringify(hello));
  ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
  ws.onclose = (ev) => {
    S.closeCode = ev.code; setState("closed", "disconnected (" + (ev.reason || ev.code) + ")"); S.lease = null;
  };
}

// --users: POST the name and password; the reply sets the session cookie (HttpOnly), then the page's
// WebSocket says only hello (the session names the operator).
async function login() {
  const operator = $("operator").value.trim(), password = $("password").value;
  $("login-error").textContent = "";
  const r = await fetch("/login", { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ operator, password }) });
  const d = await r.json().catch(() => ({ error: "HTTP " + r.status }));
  $("password").value = "";
  // loginStatus is set once the page has acted on the reply (the error shown, or the socket opening),
  // so whoever waits on it reads the page as the person sees it.
  if (!r.ok) { $("login-error").textContent = d.error; say("login refused: " + d.error); S.loginStatus = r.status; return; }
  S.loginStatus = r.status;
  openSocket({ t: "hello" });
}

function connect() {
  if (S.auth === "users") { login(); return; }
  openSocket({ t: "hello", operator: $("operator").value.trim(), token: $("token").value });
}

const isDriveKey = (code) => code in I.KEYMAP;
window.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "INPUT") return;
  if (ev.code === "KeyH") { send({ t: "handback" }); return; }
  if (!isDriveKey(ev.code)) return;
  ev.preventDefault();
  if (ev.repeat) return;
  held.add(ev.code);
  const t = performance.timeOrigin + ev.timeStamp;  // epoch ms of the key press (the benchmark reads it)
  S.keyTimes.push({ code: ev.code, t_ms: t });
  if (S.lease) S.pendingKeys.push({ code: ev.code, t_ms: t, t: ev.timeStamp, scenes: S.scenes });
  sendInput(t, ev.timeStamp);
});
window.addEventListener("keyup", (ev) => { if (held.delete(ev.code)) sendInput(undefined, ev.timeStamp); });
window.addEventListener("blur", () => { held.clear(); sendInput(); });  // a key released elsewhere never comes back
document.addEventListener("visibilitychange", () => { if (document.hidden) { held.clear(); sendInput(); } });

$("connect").addEventListener("click", connect);
$("password").addEventListener("keydown", (ev) => { if (ev.key === "Enter") connect(); });
$("logout").addEventListener("click", () => fetch("/logout", { method: "POST" }));
$("handback").addEventListener("click", () => send({ t: "handback" }));
$("ready").addEventListener("change", (ev) => send({ t: "ready", ready: ev.target.checked }));
setInterval(() => sendInput(), 20);  // 50 Hz: the console's dead-man heartbeat (the gate needs >= 20 Hz)
fetch("/config.json").then((r) => r.json()).then((c) => {
  S.auth = c.auth;
  if (c.operator && !$("operator").value) $("operator").value = c.operator;
  $("token-row").hidden = c.auth !== "token";
  $("password-row").hidden = $("logout").hidden = c.auth !== "users";
  if (c.user) { $("operator").value = c.user; openSocket({ t: "hello" }); }  // this browser's session lives on
});
requestAnimationFrame(frame);
