"""What the page draws of a city route (observation "city-v1", hiril.env.city): junction shapes,
lane lines, stop lines and their signal states, in world metres like the rest of the view.

The worker's scenes carry the route's static layout in ``extra["city_road"]`` (sample positions
s, per sample the columns' centre offsets d, per segment its s range, junction flag and shape,
signals and lane widths) and the signals' states near the ego in ``extra["city"]["signals"]``
(``[tls, link, state]``; workers before that only send the ego's next signal,
``extra["city"]["signal"]``, which is used then). :func:`city_layer` turns the layout into
polylines once per episode (sent with the page's ``road`` message as ``city``, version
:data:`CITY_LAYER_VERSION`); :func:`signals_for_page` gives each scene's states,
``{"<tls>:<link>": state}``. A scene without ``city_road`` (the synthetic road S0-S5) has neither.
"""

from __future__ import annotations

import math
from typing import Any

CITY_LAYER_VERSION = 1


def _frame(road: dict[str, Any]) -> tuple[list[list[float]], float]:
    centre, spacing = road.get("centre"), road.get("centre_spacing")
    if not centre or not isinstance(spacing, (int, float)) or spacing <= 0:
        raise ValueError("the road has no centre line (centre, centre_spacing): cannot place the city layer")
    return centre, float(spacing)


def world_point(road: dict[str, Any], s: float, d: float) -> list[float]:
    """World (x, y) of route coordinates (s along the centre line, d to its left), from the road's
    centre line (point i at s = i * centre_spacing), linear between its points."""
    centre, spacing = _frame(road)
    n = len(centre)
    u = min(max(s / spacing, 0.0), n - 1.0)
    i = min(int(u), n - 2)
    f = u - i
    (x0, y0), (x1, y1) = centre[i][:2], centre[i + 1][:2]
    tx, ty = x1 - x0, y1 - y0
    norm = math.hypot(tx, ty) or 1.0
    x, y = x0 + f * tx, y0 + f * ty
    return [round(x - d * ty / norm, 3), round(y + d * tx / norm, 3)]


def _lane_lines(road: dict[str, Any], layout: dict[str, Any], junction: set[int]) -> list[list[list[float]]]:
    """Boundaries between neighbouring columns, midway between their centres: one polyline per run of
    samples on one edge segment with the same number of columns (a lane that starts or ends breaks it)."""
    lines: list[list[list[float]]] = []
    runs: dict[int, list[list[float]]] = {}
    prev_key: tuple[int, int] | None = None
    for s, seg, cols in zip(layout["s"], layout["seg"], layout["lane_d"]):
        key = (seg, len(cols))
        if key != prev_key:
            lines += [p for p in runs.values() if len(p) >= 2]
            runs, prev_key = {}, key
        if seg in junction:
            continue
        for b in range(len(cols) - 1):
            runs.setdefault(b, []).append(world_point(road, s, 0.5 * (cols[b] + cols[b + 1])))
    lines += [p for p in runs.values() if len(p) >= 2]
    return lines


def _stops(road: dict[str, Any], layout: dict[str, Any]) -> list[dict[str, Any]]:
    """Per signalled column of an edge segment, its stop line across the lane at the segment's end."""
    out = []
    for k, seg in enumerate(layout["segments"]):
        if seg["junction"] or not any(seg["tls"]):
            continue
        rows = [i for i, g in enumerate(layout["seg"]) if g == k]
        if not rows:
            continue
        i = rows[-1]  # the last sample on this edge: the columns' offsets at the stop line
        cols, s = layout["lane_d"][i], float(seg["s1"])
        widths = seg.get("lane_width") or []
        for c, tls in enumerate(seg["tls"]):
            if tls is None or c >= len(cols):
                continue
            half = 0.5 * float(widths[c] if c < len(widths) else road.get("lane_width", 3.2))
            out.append({"key": f"{tls[0]}:{tls[1]}", "tls": tls[0], "link": int(tls[1]), "column": c,
                        "s": round(s, 3), "line": [world_point(road, s - 0.5, cols[c] - half),
                                                   world_point(road, s - 0.5, cols[c] + half)]})
    return out


def city_layer(road: dict[str, Any], scene: dict[str, Any]) -> dict[str, Any] | None:
    """The page's city layer of a scene with ``extra["city_road"]`` (else None): ``{"v", "junctions":
    [{"id", "polygon"}], "lane_lines": [polyline], "stops": [{"key", "tls", "link", "column", "s", "line"}]}``.
    ValueError for a layout it cannot read (the caller logs it and draws the plain road)."""
    layout = (scene.get("extra") or {}).get("city_road")
    if not layout:
        return None
    try:
        segments = layout["segments"]
        junction = {k for k, seg in enumerate(segments) if seg["junction"]}
        junctions = []
        for k in sorted(junction):
            seg = segments[k]
            poly = seg.get("polygon")
            if not poly:  # an older worker, or a junction without a shape: the route's strip through it
                rows = [i for i, g in enumerate(layout["seg"]) if g == k]
                if len(rows) < 2:
                    continue
                right = [world_point(road, layout["s"][i], min(layout["lane_d"][i]) - 1.6) for i in rows]
                left = [world_point(road, layout["s"][i], max(layout["lane_d"][i]) + 1.6) for i in rows]
                poly = right + left[::-1]
            shape = [[round(float(p[0]), 2), round(float(p[1]), 2)] for p in poly]
            junctions.append({"id": seg["id"], "polygon": shape})
        return {"v": CITY_LAYER_VERSION, "junctions": junctions, "lane_lines": _lane_lines(road, layout, junction),
                "stops": _stops(road, layout)}
    except (KeyError, IndexError, TypeError) as exc:
        raise ValueError(f"unreadable extra['city_road'] layout: {exc!r}") from None


def signals_for_page(scene: dict[str, Any]) -> dict[str, str] | None:
    """``{"<tls>:<link>": state}`` of a city scene's signals (None for a scene without a city part)."""
    city = (scene.get("extra") or {}).get("city")
    if not isinstance(city, dict):
        return None
    out: dict[str, str] = {}
    sig = city.get("signal")
    if isinstance(sig, dict) and sig.get("state"):
        out[f"{sig['tls']}:{sig['link']}"] = str(sig["state"])
    for item in city.get("signals") or []:
        if isinstance(item, (list, tuple)) and len(item) == 3:
            out[f"{item[0]}:{item[1]}"] = str(item[2])
    return out
