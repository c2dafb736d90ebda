"""The console's city layer (hiril.console.city_view) and the page messages that carry it: a real city
scenario (C3, the generated arterial: committed, no extra package) and a real synthetic one (S0)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from hiril.console.bridge import ROAD_MESSAGE_VERSION, PageStation, road_for_page
from hiril.console.city_view import CITY_LAYER_VERSION, city_layer, signals_for_page, world_point
from hiril.console.config import ConsoleConfig
from hiril.env import DriveEnv


def _inside(poly: list[list[float]], x: float, y: float) -> bool:
    inside, n = False, len(poly)
    for i in range(n):
        (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


@pytest.fixture(scope="module")
def c3() -> Any:
    env = DriveEnv("c3")
    env.reset(seed=0)
    yield env
    env.close()


def test_world_point_is_the_envs_route_frame(c3: Any) -> None:
    road = c3.scene().to_dict()["road"]
    for s, d in ((10.0, 0.0), (150.0, 3.2), (300.0, -1.5), (512.3, 6.0)):
        x, y, _ = c3.road.point_at(s, d)
        assert world_point(road, s, d) == pytest.approx([x, y], abs=0.05), (s, d)


def test_city_scene_gives_junctions_lanes_and_stop_lines_at_the_signals(c3: Any) -> None:
    scene = c3.scene().to_dict()
    layer = city_layer(scene["road"], scene)
    assert layer is not None and layer["v"] == CITY_LAYER_VERSION
    layout = scene["extra"]["city_road"]
    junctions = [seg for seg in layout["segments"] if seg["junction"]]
    assert [j["id"] for j in layer["junctions"]] == [seg["id"] for seg in junctions]
    for j, seg in zip(layer["junctions"], junctions):  # the junction's own shape, around the route through it
        assert len(j["polygon"]) >= 3
        x, y, _ = c3.road.point_at(0.5 * (seg["s0"] + seg["s1"]), 0.0 if seg["id"] != "A" else 3.2)
        assert _inside(j["polygon"], x, y) or min(math.dist(p, (x, y)) for p in j["polygon"]) < 6.0, seg["id"]
    assert len(layer["lane_lines"]) >= 2
    # the route's signal at junction A: one stop line per signalled column, across that lane at its end
    sig = scene["extra"]["city"]["signal"]
    stops = {st["key"]: st for st in layer["stops"]}
    st = stops[f"{sig['tls']}:{sig['link']}"]
    assert st["s"] == pytest.approx(sig["stop_s"], abs=0.01)
    mid = np.mean(np.asarray(st["line"]), axis=0)
    s_mid, d_mid, _ = c3.road.project(float(mid[0]), float(mid[1]), 0)
    assert s_mid == pytest.approx(sig["stop_s"] - 0.5, abs=0.3)
    assert math.dist(*st["line"]) == pytest.approx(c3.city.lane_width(sig["stop_s"] - 1.0, st["column"]), abs=0.3)


def test_signal_states_reach_the_page_as_libsumo_has_them(c3: Any) -> None:
    """Near a signal the scene lists every route signal's state; the page gets them keyed "tls:link"."""
    for _ in range(400):
        scene = c3.scene().to_dict()
        if scene["extra"]["city"]["signals"]:
            break
        _, _, term, trunc, _ = c3.step(np.array([0.0, 1.0], np.float32))
        assert not (term or trunc), "the episode ended before the ego came within 80 m of a signal"
    sigs = signals_for_page(scene)
    assert sigs and len(sigs) >= 3
    for key, state in sigs.items():
        tls, link = key.split(":")
        assert state == c3._require_sim().signal_state(tls)[int(link)]
    stops = {st["key"] for st in city_layer(scene["road"], scene)["stops"]}
    assert set(sigs) <= stops  # every state has its stop line to colour


def test_older_worker_messages_still_draw(c3: Any) -> None:
    """A worker without junction shapes or the signals list: the strip through each junction, the next signal."""
    scene = c3.scene().to_dict()
    old = {**scene, "extra": {
        "city_road": {**scene["extra"]["city_road"],
                      "segments": [{k: v for k, v in seg.items() if k != "polygon"}
                                   for seg in scene["extra"]["city_road"]["segments"]]},
        "city": {k: v for k, v in scene["extra"]["city"].items() if k != "signals"}}}
    layer = city_layer(old["road"], old)
    assert layer is not None and all(len(j["polygon"]) >= 4 for j in layer["junctions"])
    sig = old["extra"]["city"]["signal"]
    assert signals_for_page(old) == {f"{sig['tls']}:{sig['link']}": sig["state"]}
    with pytest.raises(ValueError, match="city_road"):
        city_layer(old["road"], {"extra": {"city_road": {"segments": [{"junction": True}]}}})


def test_synthetic_road_has_no_city_layer_and_a_v2_road_message() -> None:
    env = DriveEnv("s0")
    try:
        env.reset(seed=0)
        scene = env.scene().to_dict()
        model = dict(vars(env.model))
    finally:
        env.close()
    assert city_layer(scene["road"], scene) is None and signals_for_page(scene) is None
    msg = road_for_page({**scene, "env": {"vehicle": model, "step_length": 0.1}})
    assert msg["v"] == ROAD_MESSAGE_VERSION == 2 and msg["city"] is None
    assert msg["vehicle"] == model and msg["dt"] == 0.1 and msg["road"] is scene["road"]
    assert road_for_page(scene)["vehicle"]["wheelbase"] == model["wheelbase"]  # no layout: the model's defaults


def test_the_bridge_sends_the_city_road_once_and_signals_with_every_scene(c3: Any) -> None:
    sent: list[dict[str, Any]] = []
    page = PageStation(ConsoleConfig(zenoh="tcp/127.0.0.1:7447"), "con-x-0", "x", sent.append)
    step0 = {**c3.scene().to_dict(), "env": {"vehicle": dict(vars(c3.model)), "step_length": 0.1}}
    page._show_scene("sim-1", 3, step0, t_ns=123)
    light = {k: v for k, v in c3.scene().to_dict().items() if k != "road"}
    page._show_scene("sim-1", 3, light, t_ns=456)
    road = [m for m in sent if m["t"] == "road"]
    scenes = [m for m in sent if m["t"] == "scene"]
    assert len(road) == 1 and road[0]["v"] == 2
    assert road[0]["city"]["stops"] and road[0]["city"]["junctions"]
    assert [m["t_ns"] for m in scenes] == [123, 456]
    sig = step0["extra"]["city"]["signal"]
    assert all(m["signals"][f"{sig['tls']}:{sig['link']}"] in "rRyYgGuoOs" for m in scenes)
    # a grid thumbnail of the same worker-episode needs no second road
    page._show_thumb("sim-1", 3, {**light, "episode": 3})
    assert [m["t"] for m in sent[len(road) + len(scenes):]] == ["thumb"]
    page._show_thumb("sim-2", 0, step0)  # another worker: its road goes once, for the grid
    assert [m["t"] for m in sent[-2:]] == ["grid_road", "thumb"]
