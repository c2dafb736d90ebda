// Operator input for the console and the practice page. The mapping is pure functions (no DOM),
// unit-tested in the browser test via page.evaluate; pollInput and the alert's tones touch the
// browser (the gamepad API, WebAudio) and are shared by both pages.
// Action = [steer, accel] in [-1, 1]: steer +1 = full left, accel +1 = full throttle, -1 = full brake.
// Dead-man rule: `active` is true only while a driving key / gamepad button is held.
"use strict";

const KEYMAP = {
  ArrowLeft: "left", KeyA: "left", ArrowRight: "right", KeyD: "right",
  ArrowUp: "up", KeyW: "up", ArrowDown: "down", KeyS: "down", Space: "hold",
};

// held: a Set of KeyboardEvent.code values currently down.
function keysToAction(held) {
  const on = (name) => [...held].some((c) => KEYMAP[c] === name);
  const steer = (on("left") ? 1 : 0) - (on("right") ? 1 : 0);
  const accel = (on("up") ? 1 : 0) - (on("down") ? 1 : 0);
  const active = ["left", "right", "up", "down", "hold"].some(on);
  return { steer, accel, active };
}

const DEADZONE = 0.08;
function shape(v) {  // dead zone, then rescale to [-1, 1]
  const a = Math.abs(v);
  if (!Number.isFinite(v) || a < DEADZONE) return 0;
  return Math.sign(v) * Math.min(1, (a - DEADZONE) / (1 - DEADZONE));
}
function btn(gp, i) {
  const b = gp.buttons && gp.buttons[i];
  if (!b) return 0;
  return typeof b === "number" ? b : (b.pressed ? Math.max(b.value || 0, 1e-3) : (b.value || 0));
}

// Standard-mapping pad (or a wheel exposing axis 0 = steering): left stick x (or wheel) steers
// (right = negative steer), right trigger (button 7) throttles, left trigger (6) brakes; without
// triggers the left stick y does (up = throttle). Dead-man: A (0), a bumper (4, 5) or a trigger held.
function gamepadToAction(gp) {
  if (!gp || !gp.connected || !gp.axes || gp.axes.length < 1) return null;
  const steer = -shape(gp.axes[0]);
  const rt = btn(gp, 7), lt = btn(gp, 6);
  let accel;
  if (gp.buttons && gp.buttons.length > 7) accel = Math.max(-1, Math.min(1, rt - lt));
  else accel = gp.axes.length > 1 ? -shape(gp.axes[1]) : 0;
  const active = btn(gp, 0) > 0.5 || btn(gp, 4) > 0.5 || btn(gp, 5) > 0.5 || rt > 0.05 || lt > 0.05;
  return { steer, accel, active };
}

// Keyboard and first usable gamepad together: the gamepad wins while its dead-man is held.
function combine(keys, pad) {
  if (pad && pad.active) return pad;
  return keys;
}

// The keys held and the first connected gamepad, now: the action, and a label for the page.
function pollInput(held) {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
  const pad = pads.length ? gamepadToAction(pads[0]) : null;
  return { action: combine(keysToAction(held), pad), pad: pads.length ? "gamepad: " + pads[0].id.slice(0, 24) : "no gamepad" };
}

// The takeover alert's sound: three short square-wave tones made with WebAudio (no audio files).
// Browsers start audio only after a user gesture: unlockTones() there (it never throws);
// playTones() throws where WebAudio fails, so that the page can say so.
let audioCtx = null;
function unlockTones() {
  try { audioCtx = audioCtx || new (window.AudioContext || window.webkitAudioContext)(); } catch (e) { /* no sound */ }
}
function playTones() {
  audioCtx = audioCtx || new (window.AudioContext || window.webkitAudioContext)();
  for (let i = 0; i < 3; i++) {
    const o = audioCtx.createOscillator(), g = audioCtx.createGain(), t = audioCtx.currentTime + i * 0.22;
    o.type = "square"; o.frequency.value = 880; g.gain.value = 0.15;
    o.connect(g); g.connect(audioCtx.destination); o.start(t); o.stop(t + 0.15);
  }
}

if (typeof window !== "undefined") {
  window.hirilInput = { KEYMAP, keysToAction, gamepadToAction, combine, shape, pollInput, unlockTones, playTones };
}
