"""The console's grid of all live workers, its takeover queue and alert, and a city route drawn in the
view: a real stack on 127.0.0.1 with two sim workers on the city scenario C3 (the generated arterial
with a signalised junction; one observation layout for the gate, so both run C3), tau_risk = 0 so both
want a human, the console, and headless Chromium. The screenshot of the grid test is
docs/img/console_grid.png (set HIRIL_CONSOLE_GRID_SCREENSHOT to write it there)."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from console_helpers import ConsoleStack, login, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]

VIEW = {"width": 1100, "height": 1000}
WORKERS = ("sim-0", "sim-1")


class CityStack(ConsoleStack):
    """ConsoleStack with both sims on C3 (sim-0 seed 0, sim-1 seed 1)."""

    def _start(self, name: str, module: str, args: list[str]) -> Any:
        if module == "hiril.sim":
            args = ["c3" if i and args[i - 1] == "--scenario" else a for i, a in enumerate(args)]
        p = super()._start(name, module, args)
        if name == "sim-0":
            super()._start("sim-1", "hiril.sim", ["--worker-id", "sim-1", "--scenario", "c3", "--seed", "1",
                                                  "--time-limit-s", "60"])
        return p


@pytest.fixture(scope="module")
def stack(browser: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ConsoleStack]:
    s = CityStack(tmp_path_factory.mktemp("console-grid"))
    try:
        yield s
    finally:
        codes = s.close()
        assert codes["console"] == 0, f"the console did not exit cleanly: {codes}"


@pytest.fixture(scope="module")
def carol(browser: Any, stack: ConsoleStack) -> Iterator[Any]:
    page = browser.new_context(viewport=VIEW).new_page()
    page.station = login(page, stack.url, "carol")
    yield page
    page.context.close()


def thumb_pixels(page: Any, worker: str) -> int:
    """Pixels of the worker's thumbnail that are not the grass background (road, vehicles, lines)."""
    return int(page.evaluate(f"""(() => {{
        const c = document.querySelector('#grid .cell[data-worker="{worker}"] canvas');
        if (!c) return 0; const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 0x3a) + Math.abs(d[i + 1] - 0x5a) > 20) n++;
        return n; }})()"""))


def test_the_grid_shows_every_worker_the_queue_and_which_worker_needs_you(stack: ConsoleStack, carol: Any) -> None:
    # every live worker: a cell with its thumbnail drawn from its own scene, its DU and what drives it
    wait_until(lambda: all(carol.evaluate(f"(window.hiril.grid['{w}'] || {{}}).frames || 0") >= 2 for w in WORKERS),
               60, "a thumbnail of each worker drawn twice")
    cells = carol.evaluate("[...document.querySelectorAll('#grid .cell')].map(c => c.dataset.worker)")
    assert sorted(cells) == list(WORKERS)
    for w in WORKERS:
        assert thumb_pixels(carol, w) > 2000, w  # the road and the cars, not an empty canvas
        label = carol.inner_text(f"#grid .cell[data-worker='{w}'] .label")
        assert label.startswith(w) and "DU " in label
        assert carol.evaluate(f"window.hiril.grid['{w}'].scene.ego.speed") >= 0
    # tau_risk = 0: carol is ready, so the gate gives her one worker; the banner names it (read with the
    # lease in one evaluation: a lease can end and another begin in between)
    carol.keyboard.down("Space")  # hold the lease (dead-man closed) while the queue is read
    try:
        lease = carol.wait_for_function(
            "window.hiril.lease && window.hiril.state === 'leased' ? {...window.hiril.lease, "
            "alert: window.hiril.alertText, shown: !document.getElementById('alert').hidden} : null",
            timeout=30_000).json_value()
        assert lease["worker"] in WORKERS and lease["shown"]
        assert lease["worker"] in lease["alert"]
        # the other worker also wants a human and has none: it is in the takeover queue (waiting, then the fallback)
        other = next(w for w in WORKERS if w != lease["worker"])
        carol.wait_for_function(f"!!document.querySelector('#queue tr[data-worker=\"{other}\"]')", timeout=15_000)
        carol.wait_for_function(f"document.querySelector('#grid .cell[data-worker=\"{other}\"]').className"
                                f".includes('pending')", timeout=15_000)
        shot = Path(os.environ.get("HIRIL_CONSOLE_GRID_SCREENSHOT", str(stack.logs / "grid.png")))
        carol.keyboard.down("ArrowUp")  # drive: the predicted ego, the grid and the queue in one picture
        deadline = time.monotonic() + 40.0  # at speed and junction A in sight if it gets there (a lease may
        while time.monotonic() < deadline and not carol.evaluate(  # end, the next start at rest: a picture too)
                "!!(window.hiril.predicting && window.hiril.cur && window.hiril.cur.ego.speed > 4"
                " && window.hiril.cur.ego.distance_along_route > 100)"):
            time.sleep(0.1)
        carol.screenshot(path=str(shot), full_page=True)
        assert shot.stat().st_size > 20_000
    finally:
        carol.keyboard.up("ArrowUp")
        carol.keyboard.up("Space")
    # not ready and handed back: nobody drives either; the banner names the workers that need a human
    carol.uncheck("#ready")
    carol.keyboard.press("KeyH")
    carol.wait_for_function("!window.hiril.lease", timeout=15_000)
    carol.wait_for_function("!document.getElementById('needs').hidden", timeout=15_000)
    wait_until(lambda: all(w in carol.inner_text("#needs") for w in WORKERS), 15, "both workers named in the banner")


def test_a_city_route_is_drawn_with_its_junctions_and_signal_states(stack: ConsoleStack, carol: Any) -> None:
    """C3's junctions, lane lines and stop lines reach the page with the road, the signals' states with
    every scene, and the view draws them (in the colour of each state)."""
    carol.uncheck("#ready")  # watch, do not drive
    # a worker whose ego is still before junction A's signal (else the first: its next episode starts before it)
    before = carol.evaluate("Object.values(window.hiril.grid).filter(g => g.scene && "
                            "g.scene.ego.distance_along_route < 130).map(g => g.worker)")
    w = before[0] if before else "sim-1"
    carol.click(f"#grid .cell[data-worker='{w}']")
    wait_until(lambda: (d := carol.evaluate("window.hiril.drawnCity")) and d["worker"].startswith(w + "/")
               and d["frames"] >= 3, 30, "the city layer of sim-1 drawn")
    city = carol.evaluate("window.hiril.city")
    assert city["v"] == 1 and [j["id"] for j in city["junctions"]] == ["A", "B", "C", "D"]
    assert len(city["lane_lines"]) >= 2 and {s["tls"] for s in city["stops"]} == {"A"}
    # every stop line drawn in its state's colour; the ego's next signal (ahead of it all episode) has a state
    def with_state() -> dict | None:
        d = carol.evaluate("window.hiril.drawnCity")
        return d if any(st["state"] for st in d["stops"]) else None

    drawn = wait_until(with_state, 90, "a signal state drawn (at the latest in the worker's next episode)")
    for st in drawn["stops"]:
        want = carol.evaluate(f"hirilDraw.signalColour({repr(st['state']) if st['state'] else 'undefined'})")
        assert st["colour"] == want, st
    # on the canvas: with the ego before junction A, its stop lines in their colour and the junction's grey
    counts = carol.evaluate("""(() => {
        const S = window.hiril, D = window.hirilDraw, st = S.city.stops.find(s => S.signals && S.signals[s.key]);
        const [a, b] = st.line, mx = (a[0] + b[0]) / 2, my = (a[1] + b[1]) / 2;
        const ego = {...S.cur.ego, x: mx - 15, y: my, heading: 0};
        const c = document.createElement('canvas'); c.width = 640; c.height = 640; const ctx = c.getContext('2d');
        const count = (hex) => { const r = parseInt(hex.slice(1, 3), 16), g = parseInt(hex.slice(3, 5), 16),
            bl = parseInt(hex.slice(5, 7), 16), d = ctx.getImageData(0, 0, 640, 640).data; let n = 0;
            for (let i = 0; i < d.length; i += 4) if (d[i] === r && d[i + 1] === g && d[i + 2] === bl) n++; return n; };
        const colour = D.signalColour(S.signals[st.key]);
        D.drawScene(ctx, {...S.cur, ego, others: []}, S.road, {city: S.city, signals: S.signals});
        const withCity = [count(colour), count('#4b4b4b')];
        D.drawScene(ctx, {...S.cur, ego, others: []}, S.road, {});
        return {colour, withCity, without: [count(colour), count('#4b4b4b')]}; })()""")
    assert counts["withCity"][0] > 50 and counts["without"][0] == 0, counts
    assert counts["withCity"][1] > 500 and counts["without"][1] == 0, counts
