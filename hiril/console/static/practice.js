// Practice page: a local env of its own (hiril/console/practice.py), the console's controls and alert,
// a score per episode. Reuses input.js (keys, gamepad) and draw.js (the view).
"use strict";

const $ = (id) => document.getElementById(id);
const I = window.hirilInput, D = window.hirilDraw;
const P = window.hirilPractice = {  // page state, read by the browser test
  state: "connecting", driver: "auto", episode: -1, road: null, prev: null, cur: null, curAt: 0, scenes: 0,
  alerts: 0, beeps: 0, sent: 0, last: { steer: 0, accel: 0, active: false }, score: null, scores: [], totals: null,
  messages: [], auth: "", closeCode: 0, frames: 0,
};
const held = new Set();
let ws = null;

function say(text) {
  P.messages.push(text);
  const m = $("messages"), d = document.createElement("div");
  d.textContent = new Date().toLocaleTimeString() + " " + text; m.prepend(d);
  while (m.childNodes.length > 30) m.removeChild(m.lastChild);
}

function beep() {  // the console's alert: three tones (input.js)
  try { I.playTones(); P.beeps += 1; } catch (e) { say("sound failed: " + e); }
}

function setDriver(driver, text) {
  P.driver = driver;
  const el = $("state"); el.dataset.state = driver; el.textContent = text;
  $("alert").hidden = driver !== "you";
  $("handback").disabled = driver !== "you";
}

function send(msg) { if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify(msg)); return true; } return false; }

function sendInput() {
  const now = I.pollInput(held), a = now.action;
  $("pad").textContent = now.pad;
  P.last = a;
  $("in-steer").textContent = a.steer.toFixed(2); $("in-accel").textContent = a.accel.toFixed(2);
  $("in-active").textContent = a.active ? "HELD" : "released";
  if (send({ t: "input", steer: a.steer, accel: a.accel, active: a.active })) P.sent += 1;
}

function showScore(m) {
  const s = m.score, f = (x, d, unit) => (x == null ? "-" : x.toFixed(d) + (unit || ""));
  P.score = s; P.scores.push(s); P.totals = m.totals;
  $("sc-episode").textContent = s.episode + 1; $("sc-end").textContent = s.end.replace("_", " ");
  const rows = [["collisions", s.collisions], ["time", f(s.time_s, 1, " s")], ["distance", f(s.distance_m, 1, " m")],
    ["takeover alerts (answered)", `${s.alerts} (${s.answered})`], ["reaction, mean", f(s.reaction_s_mean, 2, " s")],
    ["you drove", f(s.seconds_in_control, 1, " s")], ["fallback braked", f(s.fallback_s, 1, " s")],
    ["lane keeping: mean |offset|", f(s.lane_offset_mean_m, 2, " m")],
    ["lane keeping: within 0.5 m", s.lane_kept == null ? "-" : (100 * s.lane_kept).toFixed(0) + "% of your steps"]];
  const tb = $("sc-table").querySelector("tbody"); tb.innerHTML = "";
  for (const [k, v] of rows) {
    const tr = document.createElement("tr");
    for (const x of [k, String(v)]) { const td = document.createElement("td"); td.textContent = x; tr.appendChild(td); }
    tb.appendChild(tr);
  }
  $("tot-episodes").textContent = m.totals.episodes; $("tot-collisions").textContent = m.totals.collisions;
  $("tot-successes").textContent = m.totals.successes;
  $("score").hidden = false; setDriver("auto", "episode over: " + s.end.replace("_", " ")); P.state = "scored";
  say(`episode ${s.episode + 1}: ${s.end}, ${s.collisions} collisions, you drove ${s.seconds_in_control.toFixed(1)} s`);
}

function onMessage(m) {
  switch (m.t) {
    case "welcome":
      $("opname").textContent = m.operator; $("rule").textContent = m.practice.alert;
      $("login").hidden = true; $("main").hidden = false; P.state = "ready";
      send({ t: "start" });
      break;
    case "error":
      if (m.fatal) { $("login-error").textContent = m.message; $("login").hidden = false; $("main").hidden = true; }
      say("error: " + m.message);
      break;
    case "road":
      P.road = m.road; P.episode = m.episode; P.prev = null; P.cur = null; P.state = "driving";
      $("episode").textContent = m.episode + 1; $("score").hidden = true; setDriver("auto", "the car drives itself");
      break;
    case "scene":
      if (m.episode !== P.episode) break;
      P.prev = P.cur; P.cur = m.scene; P.curAt = performance.now(); P.scenes += 1;
      $("speed").textContent = m.scene.ego.speed.toFixed(1); $("lat").textContent = m.scene.ego.lateral_offset.toFixed(2);
      $("du").textContent = m.du == null ? "-" : m.du.toFixed(4); $("tau").textContent = m.tau == null ? "-" : m.tau.toFixed(4);
      break;
    case "lease":
      if (m.event === "grant") {
        P.alerts += 1; setDriver("you", "TAKEOVER: you drive"); beep(); say("takeover: " + m.reason);
      } else { setDriver("auto", "the car drives itself (" + m.reason + ")"); say("back to the car: " + m.reason); }
      break;
    case "score":
      showScore(m);
      break;
  }
}

function frame(now) {
  const u = P.cur ? Math.min(1, (now - P.curAt) / 100) : 1;
  D.drawScene($("view").getContext("2d"), D.interpolate(P.prev, P.cur, u), P.road,
              { driving: P.driver === "you", waiting: "starting the practice env..." });
  P.frames += 1;
  requestAnimationFrame(frame);
}

function openSocket(hello) {
  I.unlockTones();
  ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/practice/ws");
  ws.onopen = () => ws.send(JSON.stringify(hello));
  ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
  ws.onclose = (ev) => { P.closeCode = ev.code; P.state = "closed"; setDriver("auto", "disconnected (" + (ev.reason || ev.code) + ")"); };
}

async function connect() {
  $("login-error").textContent = "";
  if (P.auth === "users") {  // as the console's page: the password sets the session cookie, then hello
    const r = await fetch("/login", { method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ operator: $("operator").value.trim(), password: $("password").value }) });
    const d = await r.json().catch(() => ({ error: "HTTP " + r.status }));
    $("password").value = "";
    if (!r.ok) { $("login-error").textContent = d.error; return; }
    openSocket({ t: "hello" });
    return;
  }
  openSocket({ t: "hello", operator: $("operator").value.trim() || "practice", token: $("token").value });
}

window.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "INPUT") return;
  if (ev.code === "KeyH") { send({ t: "handback" }); return; }
  if (!(ev.code in I.KEYMAP)) return;
  ev.preventDefault();
  if (ev.repeat) return;
  held.add(ev.code); sendInput();
});
window.addEventListener("keyup", (ev) => { if (held.delete(ev.code)) sendInput(); });
window.addEventListener("blur", () => { held.clear(); sendInput(); });
$("connect").addEventListener("click", connect);
$("next").addEventListener("click", () => { $("score").hidden = true; send({ t: "start" }); });
$("handback").addEventListener("click", () => send({ t: "handback" }));
setInterval(sendInput, 20);  // 50 Hz, as the console's page
fetch("/config.json").then((r) => r.json()).then((c) => {
  P.auth = c.auth;
  if (c.operator && !$("operator").value) $("operator").value = c.operator;
  $("token-row").hidden = c.auth !== "token";
  $("password-row").hidden = c.auth !== "users";
  if (c.user) { $("operator").value = c.user; openSocket({ t: "hello" }); }
});
requestAnimationFrame(frame);
