"""DU as a risk detector: does a high DU(s, a_RL) mean a collision or lane departure is near?

Used by ``python -m hiril.experiments.paper detector``. For each run directory and checkpoint,
exploring rollouts (the policy's own Eq. 21 noise at the checkpoint's step, no human, no
learning) on each scenario; at every step the scores of the proposed action a_RL:

* ``du``: DU(s, a_RL) of a HiRIL run's critic (its configured mode, Eq. 16-20);
* ``twin_q``: |Q1(s, a_RL) - Q2(s, a_RL)| of a TD3 run's twin critics, on that run's own rollouts;
* ``random``: U(0, 1), on the same steps as each of the above (the chance line).

A step's label for horizon k: a collision or lane departure within the next k steps of its
episode (the step itself included). Scores are compared by AUROC per k and, for DU, by a
reliability plot (event frequency per DU decile).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def auroc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` for the binary ``label`` (the Mann-Whitney U statistic,
    ties counted half); NaN when one class is absent."""
    s, y = np.asarray(score, dtype=np.float64), np.asarray(label, dtype=bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s))
    sorted_s = s[order]
    i = 0
    while i < len(s):  # average ranks over ties
        j = i
        while j + 1 < len(s) and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def event_within(events: np.ndarray, k: int) -> np.ndarray:
    """label[t] = an event (bool [T], at the step it happens) at any of steps t .. t+k-1 of the episode."""
    e = np.asarray(events, dtype=bool)
    out = np.zeros_like(e)
    for t in np.flatnonzero(e):
        out[max(0, t - k + 1):t + 1] = True
    return out


def _episodes(run: Path, checkpoint: str, scenario: str, n: int, seed: int, score_name: str) -> list[dict]:
    import torch

    from hiril.train.evaluate import env_for_run, load_policy

    cfg = json.loads((run / "config.json").read_text())
    env = env_for_run(cfg, scenario)
    try:
        agent = load_policy(run, checkpoint, env.observation_space.shape, int(env.action_space.shape[0]))
        eps = []
        for k in range(n):
            obs, _ = env.reset(seed=seed + k)
            scores, events, done = [], [], False
            while not done:
                a = agent.act(obs[None], explore=True)
                if score_name == "du":
                    s = float(agent.risk(obs[None], a)[0])
                else:  # twin_q
                    with torch.no_grad():
                        q1, q2 = agent.critic(agent._obs_tensor(obs[None]), agent._act_tensor(a, 1))
                    s = float((q1 - q2).abs()[0])
                obs, _, term, trunc, info = env.step(a[0])
                scores.append(s)
                events.append(bool(info.get("collision")) or bool(info.get("off_road")))
                done = term or trunc
            eps.append({"run": str(run), "checkpoint": checkpoint, "scenario": scenario, "seed": seed + k,
                        "score": score_name, "values": scores, "events": events})
        return eps
    finally:
        env.close()


def collect(hiril_runs: list[Path], td3_runs: list[Path], checkpoints: tuple[str, ...], scenarios: str,
            episodes: int, seed: int = 0) -> list[dict]:
    """Rollout episodes: one dict per episode with the per-step score values and events."""
    from tqdm.auto import tqdm

    from hiril.train.evaluate import parse_scenarios

    jobs = [(r, ck, sc, "du") for r in hiril_runs for ck in checkpoints for sc in parse_scenarios(scenarios)]
    jobs += [(r, ck, sc, "twin_q") for r in td3_runs for ck in checkpoints for sc in parse_scenarios(scenarios)]
    for r, ck, _, _ in jobs:
        if not (Path(r) / "checkpoints" / ck).exists():
            raise FileNotFoundError(f"{r}/checkpoints/{ck} not found; pick checkpoints the runs have "
                                    "(--detector-checkpoints)")
    rows = []
    for r, ck, sc, name in tqdm(jobs, unit="rollout set"):
        rows += _episodes(Path(r), ck, sc, episodes, 30_000 + seed * 1000, name)  # seeds apart from training's
    return rows


def labels(rows: list[dict], k: int) -> np.ndarray:
    return np.concatenate([event_within(np.array(r["events"]), k) for r in rows]) if rows else np.zeros(0, bool)


def score(rows: list[dict], horizons: tuple[int, ...], seed: int = 0) -> dict:
    """AUROC per score and horizon, with the random score on the same steps as each."""
    rng = np.random.default_rng(seed)
    out: dict = {"auroc": {}, "positives": {}, "steps": 0, "events": 0}
    for name in ("du", "twin_q"):
        sel = [r for r in rows if r["score"] == name]
        if not sel:
            continue
        vals = np.concatenate([r["values"] for r in sel])
        rand = rng.random(len(vals))
        out["auroc"][name] = {str(k): auroc(vals, labels(sel, k)) for k in horizons}
        out["auroc"][f"random (on the {name} steps)"] = {str(k): auroc(rand, labels(sel, k)) for k in horizons}
        out["steps"] += len(vals)
        out["events"] += int(sum(sum(r["events"]) for r in sel))
        for k in horizons:
            out["positives"][f"{name} k={k}"] = int(labels(sel, k).sum())
    return out


def plot_reliability(rows: list[dict], horizons: tuple[int, ...], path: Path) -> Path:
    """Event frequency within k steps per decile of DU (and of twin-Q disagreement where present)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in ("du", "twin_q") if any(r["score"] == n for r in rows)]
    fig, axes = plt.subplots(1, max(len(names), 1), figsize=(5 * max(len(names), 1), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names):
        sel = [r for r in rows if r["score"] == name]
        vals = np.concatenate([r["values"] for r in sel])
        edges = np.unique(np.quantile(vals, np.linspace(0, 1, 11)))
        idx = np.clip(np.searchsorted(edges, vals, side="right") - 1, 0, len(edges) - 2)
        for k in horizons:
            y = labels(sel, k)
            freq = [y[idx == b].mean() if np.any(idx == b) else np.nan for b in range(len(edges) - 1)]
            ax.plot(np.arange(len(freq)) + 1, freq, marker="o", label=f"k={k}")
        ax.set_xlabel(f"{name} decile (1 = lowest)")
        ax.set_ylabel("P(collision or lane departure within k steps)")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
