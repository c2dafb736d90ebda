"""The console in a real browser: a real stack on 127.0.0.1 (router, learner, gate with tau_risk = 0
so every step wants a human, one sim worker, the console server) and Debian's headless Chromium
driven by playwright. The screenshot of the intention test is docs/img/console.png (set
HIRIL_CONSOLE_SCREENSHOT to write it there)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest
from console_helpers import ConsoleStack, login, wait_until

from hiril.env.kinematics import VehicleModel, bicycle_step
from hiril.transport.messages import LeaseGrant

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

VIEW = {"width": 1100, "height": 720}


def new_page(browser: Any) -> Any:
    ctx = browser.new_context(viewport=VIEW)  # a context = its own browser profile: another operator
    return ctx.new_page()


def wait_leased(page: Any, timeout_s: float = 30.0) -> dict:
    # One evaluation reads the state and the lease: an idle console's lease ends after the 1 s
    # dead-man grace, and a second page.evaluate could land just after that revoke.
    handle = page.wait_for_function(
        "(window.hiril.state === 'leased' && window.hiril.lease) ? {...window.hiril.lease} : null",
        timeout=timeout_s * 1000)
    return dict(handle.json_value())


def ego_steers(stack: ConsoleStack, since: float) -> list[float]:
    return [s.msg.scene["ego"]["steer"] for s in stack.watch.get("obs", since) if "ego" in s.msg.scene]


@pytest.fixture(scope="module")
def alice(browser: Any, stack: ConsoleStack) -> Iterator[Any]:
    page = new_page(browser)
    page.station = login(page, stack.url, "alice")
    yield page
    if not page.is_closed():
        page.context.close()


@pytest.fixture(autouse=True)
def _keys_released(alice: Any) -> Iterator[None]:
    """A failed test leaves no key of alice's held for the next one (the page lives on)."""
    yield
    if not alice.is_closed():
        for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown", "KeyA", "KeyD", "KeyW", "KeyS"):
            alice.keyboard.up(key)


def test_takeover_alert_keys_drive_the_ego_labelled_human_and_release_hands_back(stack: ConsoleStack,
                                                                                  alice: Any) -> None:
    sid, w = alice.station, stack.watch
    assert sid == "con-alice-0"
    lease = wait_leased(alice)
    assert lease["worker"] == "sim-0"
    # Why: tau_risk 0, so DU over tau (TakeoverRequest/LeaseGrant.reason "risk"), and the page says so.
    grants = wait_until(lambda: [s.msg for s in w.get("lease") if isinstance(s.msg, LeaseGrant)
                                 and s.msg.station == sid], 5, "this console's LeaseGrant")
    assert {g.reason for g in grants} == {"risk"}
    assert alice.evaluate("window.hiril.messages.some(m => m.startsWith('takeover granted: sim-0')"
                          " && m.includes('> tau'))")
    # visual + sound, read in one evaluation (an idle lease ends after the 1 s dead-man grace)
    alice.wait_for_function("window.hiril.state === 'leased' && !document.getElementById('alert').hidden"
                            " && window.hiril.beeps >= 1", timeout=30_000)
    wait_until(lambda: alice.evaluate("window.hiril.cur !== null && window.hiril.road !== null"), 10, "a scene")
    t0 = time.monotonic()
    alice.keyboard.down("ArrowLeft")
    alice.keyboard.down("ArrowUp")
    wait_until(lambda: len(w.human_cmds(sid, t0)) >= 8, 15, "8 human commands from this console")
    shot = stack.logs / "console.png"
    alice.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000
    cmds = w.human_cmds(sid, t0)
    assert all(c.msg.paced for c in cmds)  # a person drives: wall-clock pace
    assert sum(c.msg.action == [1.0, 1.0] for c in cmds) >= 5  # full left, full throttle arrived
    assert max(ego_steers(stack, t0)) > 0.05  # the ego's steering changed: it turns left
    # The transitions of the steps this console drove: labelled human, this station, Delta = 1.
    mine = wait_until(lambda: [t for t in w.transitions(t0) if t.action_h == [1.0, 1.0]], 10, "transitions")
    assert len(mine) >= 3
    assert all(t.source == "human" and t.station == sid and t.delta == 1 and t.action == [1.0, 1.0] for t in mine)
    assert all(t.station == sid for t in w.transitions(t0) if t.source == "human")
    # The live view keeps redrawing during the takeover (its frame rate is bench/console.py's figure).
    wait_until(lambda: alice.evaluate("window.hiril.fps") >= 1, 5, "the live view redrawing")
    assert float(alice.inner_text("#speed")) >= 0.0 and alice.inner_text("#du") != "-"
    # Release: dead-man, the fallback brakes (paced), then the gate takes the car back (deadman).
    alice.keyboard.up("ArrowLeft")
    alice.keyboard.up("ArrowUp")
    t_rel = time.monotonic()
    rev = wait_until(lambda: w.revokes(sid, t_rel), 5, "the dead-man revoke")[0]
    assert rev.msg.reason in ("deadman", "released")  # released: the episode ended meanwhile
    late = [c for c in w.human_cmds(sid, t_rel + 0.15)]
    assert late == [], "input applied after the keys were released"
    fb = [c.msg for c in w.get("cmd", t_rel + 0.15) if c.t < rev.t]
    if rev.msg.reason == "deadman":
        assert fb and all(c.source == "fallback" and c.paced for c in fb)
    alice.wait_for_function("window.hiril.messages.some(m => m.includes('ended'))", timeout=5000)
    stats = alice.evaluate("window.hiril.stats")
    assert stats["takeovers"] >= 1 and stats["human_steps"] >= 3 and stats["seconds_in_control"] > 0.5


def test_the_policys_intention_is_drawn_from_the_ego_and_moves_with_it(stack: ConsoleStack, alice: Any) -> None:
    """The gate's Intention of the held worker reaches the page, which draws it from the ego's
    position of the step it was rolled from, and redraws it as the ego moves; plus the DU sparkline."""
    alice.keyboard.down("ArrowUp")  # drive: the ego moves, so must the path
    wait_leased(alice)
    try:
        first = wait_until(lambda: alice.evaluate("window.hiril.drawn"), 15, "an intention drawn")
        later = wait_until(lambda: d if ((d := alice.evaluate("window.hiril.drawn"))["episode"] != first["episode"]
                                         or d["step"] >= first["step"] + 5) else None,
                           15, "the intention of a later step drawn")
        egos = {(s.msg.episode, s.msg.step): s.msg.scene["ego"] for s in stack.watch.get("obs")
                if "ego" in s.msg.scene}
        for d in (first, later):  # point 0 is the ego's centre at the step it was rolled from
            ego = egos[(d["episode"], d["step"])]  # (rebuilt by the gate from the policy's observation)
            assert d["first"] == pytest.approx([ego["x"], ego["y"]], abs=0.01), (d, ego)
            assert d["points"] >= 2 and d["du"][0] >= 0 and d["tau"] == 0.0
        ego0, ego1 = egos[(first["episode"], first["step"])], egos[(later["episode"], later["step"])]
        if later["episode"] == first["episode"] and math.dist((ego0["x"], ego0["y"]), (ego1["x"], ego1["y"])) > 0.05:
            assert math.dist(later["first"], first["first"]) > 0.05  # the ego moved: so did the path
        assert later["frames"] > first["frames"]  # redrawn every frame it matches the scene
        # the picture for docs/console.md: the ego at speed (up to 10 s more of throttle), its path ahead
        deadline = time.monotonic() + 10.0  # (a slower ego, e.g. an episode ended meanwhile, is a picture too)
        while time.monotonic() < deadline and float(alice.inner_text("#speed")) <= 6.0:
            time.sleep(0.1)
        shot = Path(os.environ.get("HIRIL_CONSOLE_SCREENSHOT", str(stack.logs / "intention.png")))
        alice.screenshot(path=str(shot))
        assert shot.stat().st_size > 10_000
    finally:
        alice.keyboard.up("ArrowUp")
    # drawScene draws it: the current scene with and without a 10 m intention ahead of the ego differs
    differing = alice.evaluate("""(() => {
        const c = document.createElement('canvas'); c.width = 640; c.height = 640;
        const ctx = c.getContext('2d'), S = window.hiril, D = window.hirilDraw, e = S.cur.ego;
        const it = {path: [[e.x, e.y], [e.x + 10 * Math.cos(e.heading), e.y + 10 * Math.sin(e.heading)]],
                    du: [0, 1], du_at: [0, 1], tau: 0.5, dt: 0.1, end: 'horizon'};
        D.drawScene(ctx, S.cur, S.road, {}); const a = ctx.getImageData(0, 0, 640, 640).data;
        D.drawScene(ctx, S.cur, S.road, {intention: it}); const b = ctx.getImageData(0, 0, 640, 640).data;
        let n = 0; for (let i = 0; i < a.length; i += 4) if (a[i] !== b[i] || a[i + 1] !== b[i + 1]) n++;
        return n; })()""")
    assert differing > 200
    # the colour scale switches at tau: red above it, green to yellow below it
    assert alice.evaluate("hirilDraw.duColour(0.2, 0.1)") == "#e53935"
    assert alice.evaluate("hirilDraw.duColour(0.0, 0.1)") == "rgb(76, 175, 80)"
    assert alice.evaluate("hirilDraw.duAlong({path: [[0,0],[1,0],[2,0],[3,0]], du: [0, 1], du_at: [0, 2]})") == [
        0, 0.5, 1, 1]
    # the DU sparkline has samples of the last 10 s and drew them
    assert alice.evaluate("window.hiril.duHist.length") >= 3
    assert alice.evaluate("""(() => { const d = document.getElementById('spark').getContext('2d')
        .getImageData(0, 0, 400, 48).data; let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] > 60) n++; return n; })()""") > 20


def test_the_operators_panel_shows_this_stations_workload_from_the_gate(stack: ConsoleStack, alice: Any) -> None:
    """Alice has been alerted, answered with held keys and driven (the tests above): the gate's books
    (hiril.metrics.OperatorWorkload, in its Metrics) reach her page's Operators panel."""
    sid = alice.station
    got = wait_until(lambda: (w := alice.evaluate(f"window.hiril.workload && window.hiril.workload.stations['{sid}']"))
                     and w.get("answered", 0) >= 1 and w, 15, "alice's workload from the gate")
    assert got["takeovers"] >= got["answered"] >= 1 and got["steps"] >= 3 and got["held_s"] > 0.5
    assert math.isfinite(got["reaction_s_p50"]) and got["reaction_s_p50"] > 0  # alert -> first held key; no time bound
    row = alice.inner_text(f"#workload tr[data-station='{sid}']")
    assert sid in row and " s" in row


def _predict_py(ego: dict, t0: float, t1: float, cmds: list[dict], model: VehicleModel, dt: float) -> list[float]:
    """The env's model over [t0, t1] ms with the page's command timeline, split as DriveEnv.step splits a
    paced step: at every step boundary t0 + k dt and at every command change."""
    cuts = sorted({t1, *[t0 + k * 1000 * dt for k in range(1, int((t1 - t0) / (1000 * dt)) + 1)],
                   *[c["t"] for c in cmds if t0 < c["t"] < t1]})
    x, y, psi, v = ego["x"], ego["y"], ego["heading"], ego["speed"]
    t = t0
    for end in cuts:
        if end <= t:
            continue
        cmd = [c for c in cmds if c["t"] <= t][-1]
        x, y, psi, v = bicycle_step(x, y, psi, v, model.steer_angle(cmd["steer"]), model.acceleration(cmd["accel"]),
                                    (end - t) / 1000, model)
        t = end
    return [x, y, psi, v]


def test_a_key_press_moves_the_ego_before_the_next_state_arrives(stack: ConsoleStack, alice: Any) -> None:
    """Client-side prediction: the page drives the held ego with the env's bicycle model and the
    operator's input at once; a key press shows in a frame drawn before the next state message; the
    drawn ego never moves more than the documented snap (predict.js SNAP_M, SNAP_RAD) beyond its own
    motion between two frames when a state arrives."""
    model = VehicleModel()
    # the page's model is the env's: same Euler step, same pieces (step boundaries, input changes)
    ego = {"x": 3.0, "y": -2.0, "heading": 3.1, "speed": 4.0, "steer": 0.0}
    cmds = [{"t": -5.0, "steer": 0.0, "accel": 1.0}, {"t": 37.0, "steer": 1.0, "accel": 0.5},
            {"t": 160.0, "steer": -0.3, "accel": -1.0}, {"t": 161.5, "steer": 0.2, "accel": 0.0}]
    for t1 in (20.0, 100.0, 250.0, 730.0):
        got = alice.evaluate(f"(() => {{ const p = hirilPredict.predict({ego}, 0, {t1}, {cmds}, {asdict(model)}, 0.1);"
                             " return [p.x, p.y, p.heading, p.speed]; })()".replace("True", "true"))
        assert got == pytest.approx(_predict_py(ego, 0.0, t1, cmds, model, 0.1), abs=1e-9), t1
    alice.keyboard.down("ArrowUp")  # at speed, so that a steering key turns the ego at once
    try:
        wait_leased(alice)
        wait_until(lambda: alice.evaluate("!!(window.hiril.predicting && window.hiril.cur"
                                          " && window.hiril.cur.ego.speed > 2)"), 20, "the held ego predicted at speed")
        found = None
        for _ in range(12):  # a frame between the press and the next state: most presses have several
            n = alice.evaluate("window.hiril.responses.length")
            alice.keyboard.down("ArrowLeft")
            time.sleep(0.25)
            alice.keyboard.up("ArrowLeft")
            time.sleep(0.15)
            rs = alice.evaluate(f"window.hiril.responses.slice({n})")
            left = [r for r in rs if r["code"] == "ArrowLeft" and r["states_between"] == 0]
            if left:
                found = left[0]
                break
        assert found, "no frame drew a key press before the next state arrived"
        assert found["frame_ms"] >= found["key_ms"]
        assert found["steer"] == pytest.approx(model.max_steer)  # the wheels drawn at full left
        assert found["pose"]["heading_gain"] > 1e-5  # turned left of where it would be without the key
        # States keep coming while the ego is held and each is reconciled (on a loaded machine the worker
        # may step slowly: wait for them rather than take what came during the presses). The figures and
        # the frame log are read together, when they are there: a lease that ends (the episode's end)
        # resets both, and two reads could fall on either side of it.
        seen: dict = {}

        def reconciled() -> bool:
            got = alice.evaluate("(() => { const p = window.hiril.pred;"
                                 " return p.stats.reconciled >= 5 && p.log.length >= 10"
                                 " ? {stats: p.stats, log: p.log} : null; })()")
            seen.update(got or {})
            return got is not None

        wait_until(reconciled, 60, "states reconciled with the prediction while the ego is held")
        stats, log = seen["stats"], seen["log"]
    finally:
        alice.keyboard.up("ArrowUp")
    snap_m, snap_rad = alice.evaluate("[hirilPredict.SNAP_M, hirilPredict.SNAP_RAD]")
    assert stats["reconciled"] >= 5 and len(log) >= 10, stats  # states came and were reconciled
    for f in log:  # drawn vs where the previous frame's prediction puts the ego at this frame's time
        assert math.hypot(f["x"] - f["cx"], f["y"] - f["cy"]) <= snap_m + 1e-9, f
        assert abs(math.remainder(f["h"] - f["ch"], 2 * math.pi)) <= snap_rad + 1e-9, f


def test_hand_back_button(stack: ConsoleStack, alice: Any) -> None:
    sid, w = alice.station, stack.watch
    t0 = time.monotonic()
    alice.keyboard.down("KeyD")  # drive right, held: from now on the dead-man cannot end a lease
    wait_leased(alice)  # tau_risk = 0: the gate asks again at once
    wait_until(lambda: len(w.human_cmds(sid, t0)) >= 3, 10, "input from the held key")
    for _ in range(3):  # a lease the gate ended for 0.2 s of input silence before the click (a browser
        # stalled on a loaded machine) is not the button's: take the next one, a bounded number of times
        lease = wait_leased(alice)  # the lease the button hands back (an idle one may have ended before the key)
        alice.click("#handback")
        t_click = time.monotonic()
        epoch = lease["epoch"]
        rev = wait_until(lambda e=epoch: [r for r in w.revokes(sid, t0) if r.msg.epoch == e], 5, "the revoke")[0]
        if not (rev.msg.reason == "silence" and rev.t < t_click):
            break
    alice.keyboard.up("KeyD")
    assert rev.msg.reason in ("handback", "released"), (rev.msg.reason, rev.t - t_click)
    assert rev.t - t_click < 1.0
    assert not [c for c in w.human_cmds(sid, rev.t + 0.05) if c.msg.epoch == epoch]
    assert all(c.msg.action[0] == -1.0 for c in w.human_cmds(sid, t0 + 0.3))  # KeyD = steer right


def test_two_consoles_only_the_holder_moves_the_ego(browser: Any, stack: ConsoleStack, alice: Any) -> None:
    w = stack.watch
    bob = new_page(browser)
    try:
        bob.station = login(bob, stack.url, "bob")
        assert bob.station == "con-bob-1"
        steer = {alice.station: 1.0, bob.station: -1.0}  # alice holds Left, bob holds Right, both all along
        t0 = time.monotonic()
        alice.keyboard.down("ArrowLeft")
        bob.keyboard.down("ArrowRight")
        wait_until(lambda: alice.evaluate("window.hiril.state") == "leased"
                   or bob.evaluate("window.hiril.state") == "leased", 30, "a takeover of either console")
        holder, other = (alice, bob) if alice.evaluate("window.hiril.state") == "leased" else (bob, alice)
        other.wait_for_function("window.hiril.state === 'watching'", timeout=5000)  # sees it as taken
        assert "sim-0" in other.inner_text("#state")
        # Its roster (published every roster period, so it may lag the lease by one) names a console as
        # sim-0's holder; on a loaded machine the lease may already have changed hands, hence either console.
        holders = f"['{alice.station}', '{bob.station}']"
        other.wait_for_function(
            f"[...document.querySelectorAll('#roster tr')].some(r => r.dataset.worker === 'sim-0' && "
            f"{holders}.includes(r.dataset.station))", timeout=10_000)
        t1 = time.monotonic()
        # Both keep their keys down: the lease may change hands (a new epoch) after this point, e.g.
        # when the holder misses its input window on a loaded machine, so count either station's.
        try:
            wait_until(lambda: sum(len(w.human_cmds(p.station, t1)) for p in (alice, bob)) >= 8, 15,
                       "8 human commands from the consoles")
        except AssertionError as e:
            raise AssertionError(f"{e}\n{stack.story(t0)}") from None
        bob.keyboard.up("ArrowRight")
        alice.keyboard.up("ArrowLeft")
        grants = {(s.msg.station, s.msg.epoch) for s in w.get("lease") if isinstance(s.msg, LeaseGrant)}
        human = [c.msg for c in w.get("cmd", t0) if c.msg.source == "human"]
        assert human
        for c in human:  # every human step: the station holding that lease epoch, with that station's key
            assert (c.station, c.epoch) in grants, (c.station, c.epoch, grants)
            assert c.action[0] == steer[c.station], (c.station, c.action)
        during = [c.msg for c in w.get("cmd", t1) if c.msg.source == "human"]
        assert during  # while the other watched, only the holder drives (until a revoke of its lease)
        assert during[0].station == holder.station or w.revokes(holder.station, t1), (
            during[0].station, stack.story(t0))
        for prev, c in zip(during, during[1:]):  # control changes hands only through a new lease epoch
            # (on a loaded machine the holder can miss its 200 ms input window and lose the lease)
            assert c.station == prev.station or c.epoch > prev.epoch, (prev.station, prev.epoch, c.station, c.epoch)
        sign = 1.0 if holder is alice else -1.0
        assert max(sign * x for x in ego_steers(stack, t1)) > 0.05  # the ego turns the holder's way
    finally:
        bob.context.close()


def test_closing_the_tab_mid_takeover_revokes_the_lease_and_no_input_follows(stack: ConsoleStack, alice: Any) -> None:
    """The lease ends (hand-back, liveliness or input silence) and nothing of the tab is applied after.
    How fast is a bench figure (bench/console.py), not a pass mark: under load it took 0.7 s."""
    sid, w = alice.station, stack.watch
    wait_leased(alice)
    alice.keyboard.down("ArrowUp")
    t0 = time.monotonic()
    wait_until(lambda: len(w.human_cmds(sid, t0)) >= 3, 10, "input from the held key")
    t_close = time.monotonic()
    alice.context.close()  # the tab (and its profile) goes away mid-takeover, key still held
    rev = wait_until(lambda: w.revokes(sid, t_close), 5, "the revoke of the closed tab's lease")[0]
    assert rev.msg.reason in ("handback", "liveliness", "silence", "deadman")  # deadman: keys released on close
    time.sleep(0.5)
    assert not w.human_cmds(sid, rev.t + 0.02), "input of the closed tab applied after the revoke"


def test_gamepad_and_keyboard_mapping(browser: Any, stack: ConsoleStack) -> None:
    page = new_page(browser)
    try:
        page.goto(stack.url)
        ev = lambda expr: page.evaluate(expr)  # noqa: E731
        pad = "({connected: true, id: 'fake', axes: %s, buttons: %s})"
        def b(*v: float) -> str:
            return "[" + ",".join(f"{{pressed: {'true' if x > 0.5 else 'false'}, value: {x}}}" for x in v) + "]"

        idle = b(0, 0, 0, 0, 0, 0, 0, 0)
        # stick hard left, no button: steer +1 but the dead-man is open
        assert ev(f"hirilInput.gamepadToAction({pad % ('[-1, 0]', idle)})") == {"steer": 1, "accel": 0,
                                                                              "active": False}
        # right trigger half: throttle 0.5, held; stick inside the dead zone: no steer
        got = ev(f"hirilInput.gamepadToAction({pad % ('[0.05, 0]', b(0, 0, 0, 0, 0, 0, 0, 0.5))})")
        assert got == {"steer": 0, "accel": 0.5, "active": True}
        # left trigger full + stick right: brake, steer right
        got = ev(f"hirilInput.gamepadToAction({pad % ('[1, 0]', b(0, 0, 0, 0, 0, 0, 1, 0))})")
        assert got == {"steer": -1, "accel": -1, "active": True}
        # a wheel with few buttons: axis 1 is the pedal (up = throttle); A button = dead-man
        got = ev(f"hirilInput.gamepadToAction({pad % ('[-0.54, -1]', b(1, 0))})")
        assert got["active"] and got["accel"] == 1 and got["steer"] == pytest.approx(0.5)
        assert ev("hirilInput.gamepadToAction({connected: false, axes: [], buttons: []})") is None
        assert ev("hirilInput.keysToAction(new Set(['KeyA', 'KeyW']))") == {"steer": 1, "accel": 1, "active": True}
        assert ev("hirilInput.keysToAction(new Set(['ArrowRight', 'ArrowDown']))") == {"steer": -1, "accel": -1,
                                                                                        "active": True}
        assert ev("hirilInput.keysToAction(new Set(['Space']))") == {"steer": 0, "accel": 0, "active": True}
        assert ev("hirilInput.keysToAction(new Set(['KeyQ']))") == {"steer": 0, "accel": 0, "active": False}
        assert ev("hirilInput.combine({steer: 1, accel: 0, active: true}, {steer: -1, accel: 1, active: false})")[
            "steer"] == 1  # a pad with its dead-man open does not override the keys
    finally:
        page.context.close()


def test_the_page_says_why_a_takeover_is_asked_for(browser: Any, stack: ConsoleStack) -> None:
    """The page's words for each TakeoverRequest/LeaseGrant reason (the gate's side is checked in
    tests/services/test_parity.py): a look-ahead takeover is not called "DU > tau", because its DU
    is under tau. Fed to the page's own message handler on a page that is not logged in."""
    page = new_page(browser)
    try:
        page.goto(stack.url)
        def last_message(msg: str) -> str:
            page.evaluate(f"onMessage({msg})")
            return str(page.evaluate("window.hiril.messages[window.hiril.messages.length - 1]"))

        said = last_message("{t: 'request', worker: 'sim-7', du: 0.031, tau: 0.12, reason: 'lookahead'}")
        assert "sim-7" in said and "ends in a collision" in said and "> tau" not in said
        said = last_message("{t: 'request', worker: 'sim-8', du: 0.5, tau: 0.12, reason: 'risk'}")
        assert "sim-8 (DU 0.500 > tau 0.120)" in said
        said = last_message("{t: 'request', worker: 'sim-9', du: 0, tau: 0.12, reason: 'monitor'}")
        assert "danger rule" in said
        last_message("{t: 'lease', event: 'grant', worker: 'sim-7', epoch: 3, du: 0.031, reason: 'lookahead'}")
        assert page.inner_text("#alert").endswith("sim-7 needs you: collision ahead")
    finally:
        page.context.close()
