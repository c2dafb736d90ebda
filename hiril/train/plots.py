"""PNG plots of training curves (matplotlib, Agg backend; no display needed)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np


def _smooth(x: np.ndarray, window: int) -> np.ndarray:
    if len(x) == 0 or window <= 1:
        return x
    w = min(window, len(x))
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0))
    out = np.empty(len(x))
    for i in range(len(x)):
        lo = max(0, i - w + 1)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def _finish(fig, axes, out_path: str | Path, title: str) -> Path:
    """Legend, title, layout; write the PNG (creating its folder) and close the figure."""
    import matplotlib.pyplot as plt

    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return out_path


def plot_training_curves(
    runs: Mapping[str, Sequence[Iterable[Mapping]]],
    out_path: str | Path,
    window: int = 20,
    title: str = "",
) -> Path:
    """Plot reward, surviving distance, collision and intervention rates per episode.

    Args:
        runs: label -> list of seeds, each an iterable of episode records (EpisodeMetrics.to_dict()).
            Several seeds are drawn as mean with a +-1 std band, as in the paper's Fig. 3.
        out_path: PNG file to write.
        window: moving-average window in episodes.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("reward", "episode reward (no shaping)"),
        ("distance_m", "surviving distance (m)"),
        ("collision", "collision rate"),
        ("step_intervention_rate", "step-based intervention rate"),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    for label, seeds in runs.items():
        seed_recs = [list(s) for s in seeds]
        if not seed_recs or not all(seed_recs):
            continue
        n = min(len(s) for s in seed_recs)
        for ax, (key, ylabel) in zip(axes, panels):
            curves = np.stack([
                _smooth(np.array([float(r.get(key, 0.0)) for r in s[:n]]), window) for s in seed_recs
            ])
            mean, std = curves.mean(0), curves.std(0)
            x = np.arange(1, n + 1)
            ax.plot(x, mean, label=label)
            if len(seed_recs) > 1:
                ax.fill_between(x, mean - std, mean + std, alpha=0.2)
            ax.set_xlabel("episode")
            ax.set_ylabel(ylabel)
    return _finish(fig, axes, out_path, title)


def plot_eval_curves(
    runs: Mapping[str, Sequence[Sequence[Mapping]]],
    out_path: str | Path,
    title: str = "",
) -> Path:
    """Greedy success and collision rates of the periodic evaluations (eval.jsonl rows).

    Args:
        runs: label -> list of seeds, each a sequence of eval rows ({"episode", "success_rate",
            "collision_rate", ...}). Several seeds: mean line with a min-max band.
        out_path: PNG file to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("success_rate", "greedy success rate"), ("collision_rate", "greedy collision rate")]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.4))
    for label, seeds in runs.items():
        seed_rows = [list(s) for s in seeds if s]
        if not seed_rows:
            continue
        n = min(len(s) for s in seed_rows)
        x = np.array([float(r["episode"]) for r in seed_rows[0][:n]])
        for ax, (key, ylabel) in zip(axes, panels):
            curves = np.array([[float(r[key]) for r in s[:n]] for s in seed_rows])
            ax.plot(x, curves.mean(0), marker="o", ms=3, label=label)
            if len(seed_rows) > 1:
                ax.fill_between(x, curves.min(0), curves.max(0), alpha=0.2)
            ax.set_xlabel("training episode")
            ax.set_ylabel(ylabel)
            ax.set_ylim(-0.03, 1.03)
    return _finish(fig, axes, out_path, title)
