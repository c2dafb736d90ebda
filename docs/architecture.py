"""Draws docs/img/architecture.png: the processes of a distributed run and the Zenoh keys between them.

    python docs/architecture.py            # rewrites docs/img/architecture.png

``FLOWS`` below is the diagram's source: (writer, reader, key method of hiril.transport.keys.Keys,
what travels). tests/test_docs.py checks it against the code: every key of ``Keys`` is drawn,
and every drawn key exists, so a key added to the protocol without a place here fails the tests.
"""

from __future__ import annotations

import sys
from pathlib import Path

FLOWS: list[tuple[str, str, str, str]] = [
    ("sim", "gate", "obs", "StepObs"),
    ("gate", "sim", "cmd", "ActionCmd"),
    ("sim", "gate", "steps", "Transition (local inference)"),
    ("gate", "sim", "tau", "TauState"),
    ("sim", "station", "scene", "scene (get)"),
    ("gate", "station", "takeover_request", "TakeoverRequest"),
    ("gate", "station", "lease", "LeaseGrant / Revoke"),
    ("station", "gate", "station_input", "OperatorInput"),
    ("station", "gate", "station_status", "StationStatus"),
    ("gate", "learner", "transitions", "Transition"),
    ("learner", "gate", "weights_meta", "WeightsMeta"),
    ("learner", "gate", "weights_blob", "weights (get)"),
    ("learner", "gate", "learner_progress", "LearnerProgress"),
    ("gate", "station", "roster", "Roster"),
    ("gate", "station", "intention", "Intention"),
    ("any", "any", "metrics", "Metrics"),
    ("any", "any", "alive", "liveliness"),
]
"""(writer, reader, Keys method, payload). Subscriptions to many keys (obs_all, ...) are the same keys."""

WILDCARDS = {"all", "obs_all", "steps_all", "station_input_all", "station_status_all", "transitions_all", "metrics_all",
             "alive_all", "intention_all"}
"""Keys methods that are subscriptions over keys already drawn, or the run's whole tree."""

BOXES = {  # name: (x, y, label)
    "sim": (0.12, 0.72, "hiril.sim  (xN)\nlibsumo DriveEnv"),
    "gate": (0.50, 0.72, "hiril.gate\ndecision + arbitration"),
    "learner": (0.88, 0.72, "hiril.learner\nreplay, updates, weights"),
    "station": (0.50, 0.18, "hiril.operator / hiril.console  (xM)\nsimulated or people"),
}


def key_methods() -> set[str]:
    """The key methods of hiril.transport.keys.Keys (what the protocol has)."""
    from hiril.transport.keys import Keys

    names = {n for n, v in vars(Keys).items() if not n.startswith("_") and (callable(v) or isinstance(v, property))}
    return names - {"parse_alive", "chunk", "root"}


def draw(path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 6.2))
    ax.set_axis_off()
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    for x, y, label in BOXES.values():
        ax.text(x, y, label, ha="center", va="center", fontsize=10,
                bbox={"boxstyle": "round,pad=0.6", "fc": "#eef3fb", "ec": "#3a5a8c"})
    pairs: dict[tuple[str, str], list[str]] = {}
    for w, r, key, payload in FLOWS:
        if w in BOXES and r in BOXES:
            pairs.setdefault((w, r), []).append(f"{key}: {payload}")
    for (w, r), labels in pairs.items():
        (x0, y0, _), (x1, y1, _) = BOXES[w], BOXES[r]
        back = (r, w) in pairs
        off = 0.03 if back else 0.0
        horizontal = abs(y1 - y0) < 1e-6
        dx, dy = (0.0, off if x1 > x0 else -off) if horizontal else (off if y1 < y0 else -off, 0.0)
        sx, sy, ex, ey = x0 + dx, y0 + dy, x1 + dx, y1 + dy
        shrink = 0.11 if horizontal else 0.12
        ax.annotate("", xy=(ex - (ex - sx) * shrink, ey - (ey - sy) * shrink),
                    xytext=(sx + (ex - sx) * shrink, sy + (ey - sy) * shrink),
                    arrowprops={"arrowstyle": "->", "color": "#555", "lw": 1.3})
        mx, my = (sx + ex) / 2, (sy + ey) / 2
        if not horizontal and abs(ex - sx) > 0.05:  # diagonal: label beside its first third, out of the way
            ax.text(sx + (ex - sx) * 0.3 - 0.01, sy + (ey - sy) * 0.3, "\n".join(labels), fontsize=7.5,
                    ha="right", va="center", color="#222")
            continue
        ax.text(mx + (0 if horizontal else 0.02 * (1 if dx >= 0 else -1)), my + (0.045 * (1 if dy >= 0 else -1)
                if horizontal else 0), "\n".join(labels), fontsize=7.5, ha="center" if horizontal else
                ("left" if dx >= 0 else "right"), va="center", color="#222")
    ax.text(0.5, 0.98, "Keys under hiril/<run>/v1/ (docs/protocol.md). Every process also publishes "
            "metrics/<role>/<id> and holds a liveliness token alive/<role>/<id>.", ha="center", va="top", fontsize=8.5)
    ax.text(0.5, 0.02, "One Zenoh router; processes connect as clients or peers (peers link directly, skipping "
            "the router on the step loop).", ha="center", va="bottom", fontsize=8.5)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    print(draw(Path(__file__).resolve().parent / "img" / "architecture.png"))
