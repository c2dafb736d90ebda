// Operator input mapping: pure functions (no DOM), unit-tested in the browser test via page.evaluate.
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

if (typeof window !== "undefined") {
  window.hirilInput = { KEYMAP, keysToAction, gamepadToAction, combine, shape };
}
