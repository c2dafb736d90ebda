"""hiril.experiments.paper: every figure's arms are valid training commands, its statistics are
right, and the random-control figure, Fig. 7b, the detector and the cost table run end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hiril.experiments.detector import auroc, event_within
from hiril.experiments.paper import (
    TRAINING_FIGURES,
    PaperConfig,
    arms,
    compare_config,
    intervention_intervals,
    pareto_front,
)


@pytest.mark.parametrize("figure", TRAINING_FIGURES)
def test_every_arm_of_every_figure_parses_as_the_training_it_names(figure: str, tmp_path: Path) -> None:
    import tyro

    from hiril.experiments.compare import _train_cmd
    from hiril.train.config import TrainConfig

    c = PaperConfig(figure=figure, runs_root=tmp_path)
    cc = compare_config(c)
    cfgs = {a.name: tyro.cli(TrainConfig, args=_train_cmd(cc, a, 0)[3:]) for a in cc.arm_list()}
    assert len(cfgs) == len(arms(c)) >= 2
    for name, cfg in cfgs.items():
        assert cfg.run_dir == tmp_path / f"{name}__0" and cfg.episodes == 400
        cfg.agent_config()  # an option the arm's algorithm lacks would raise here
    # The same arms trained by the distributed stack (--runtime distributed): hiril.up takes them as they are.
    from hiril.up.stack import UpConfig

    dc = compare_config(PaperConfig(figure=figure, runs_root=tmp_path, runtime="distributed", parallel=1))
    for a in dc.arm_list():
        up = tyro.cli(UpConfig, args=_train_cmd(dc, a, 0)[3:])
        emb = cfgs[a.name]
        assert (up.algo, up.model) == (emb.algo, (emb.operator,))
        assert (up.intervention, up.agent) == (emb.intervention, emb.agent)
        assert up.run_dir == tmp_path / f"{a.name}__0" and up.episodes == 400
    if figure == "random":
        assert cfgs["random"].intervention.takeover_score == "random"
        assert cfgs["hiril"].intervention.takeover_score == "du"
    if figure == "fig5":
        assert {(x.algo, x.operator) for x in cfgs.values()} == {
            (a, o) for a in ("hiril", "iarl", "hula") for o in ("expert", "erroneous", "novice")}
    if figure == "fig6":
        assert {(x.agent.du_mode, x.intervention.threshold) for x in cfgs.values()} == {
            (m, t) for m in ("dual", "epistemic", "aleatoric") for t in ("fixed", "budget")}
    if figure == "fig7a":
        assert sorted(x.intervention.tau_risk for n, x in cfgs.items() if n.startswith("tau")) == list(c.sweep_tau)
        assert sorted(x.intervention.budget_end for n, x in cfgs.items() if n.startswith("budget")) == \
            sorted(c.sweep_budget)
    if figure == "fig8":
        assert not cfgs["no-rd"].agent.risk_difference and not cfgs["no-shaping"].intervention.shaping
        assert not cfgs["no-bc"].agent.bc and cfgs["full"].agent.bc and cfgs["full"].intervention.shaping


def test_auroc_is_the_fraction_of_positive_negative_pairs_ranked_right() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        s = rng.integers(0, 6, 40).astype(float)  # many ties
        y = rng.random(40) < 0.3
        pos, neg = s[y], s[~y]
        brute = np.mean([(p > q) + 0.5 * (p == q) for p in pos for q in neg])
        assert auroc(s, y) == pytest.approx(brute)
    assert auroc(np.arange(10), np.arange(10) >= 5) == 1.0 and auroc(-np.arange(10), np.arange(10) >= 5) == 0.0
    assert np.isnan(auroc(np.ones(4), np.zeros(4, bool)))


def test_event_within_k_marks_the_k_steps_up_to_each_event() -> None:
    e = np.zeros(10, bool)
    e[[3, 9]] = True
    assert event_within(e, 1).tolist() == e.tolist()
    assert np.flatnonzero(event_within(e, 3)).tolist() == [1, 2, 3, 7, 8, 9]


def test_intervention_intervals_and_pareto_front() -> None:
    eps = [{"human_steps": h, "steps": 10} for h in [10] * 50 + [0] * 25 + [5] * 25]
    iv = intervention_intervals(eps)
    assert [(x["first"], x["last"]) for x in iv] == [(0, 49), (50, 99)]
    assert iv[0]["step_rate"] == 1.0 and iv[0]["episode_rate"] == 1.0 and iv[0]["step_rate_std"] == 0.0
    assert iv[1]["step_rate"] == 0.25 and iv[1]["episode_rate"] == 0.5 and iv[1]["step_rate_std"] == pytest.approx(0.25)
    assert pareto_front([(1, 5), (2, 2), (3, 3), (4, 1), (2, 6)]) == [(1, 5), (2, 2), (4, 1)]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_random_control_fig7b_detector_and_cost_run_end_to_end(tmp_path: Path) -> None:
    out, runs = tmp_path / "random", tmp_path / "runs"
    tiny = "--extra=--max-steps 60 --learning-starts 32 --eval-every 1 --eval-episodes 1"
    cmd = [sys.executable, "-m", "hiril.experiments.paper", "random", "--seeds", "0", "--episodes", "2",
           "--eval-scenarios", "0,1", "--eval-episodes", "1", "--out", str(out), "--runs-root", str(runs), tiny]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    page = (out / "README.md").read_text()
    assert "| hiril |" in page and "| random |" in page and "python -m hiril.experiments.paper random" in page
    assert (out / "random.png").stat().st_size > 5000 and (out / "interventions.png").stat().st_size > 5000
    s = json.loads((out / "summary.json").read_text())
    assert s["algos"]["random"]["arm"]["args"] == ["--takeover-score", "random"]
    cfg = json.loads((runs / "random__0" / "config.json").read_text())
    assert cfg["intervention"]["takeover_score"] == "random"
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "2 of 2 trainings already done" in again.stdout

    b = subprocess.run([sys.executable, "-m", "hiril.experiments.paper", "fig7b", "--out", str(tmp_path / "7b"),
                        "--from-runs", str(runs / "hiril__0"), str(runs / "random__0")],
                       capture_output=True, text=True, timeout=120)
    assert b.returncode == 0, b.stderr[-3000:]
    assert (tmp_path / "7b" / "fig7b.png").stat().st_size > 5000
    assert "| 0-1 |" in (tmp_path / "7b" / "README.md").read_text()

    d = subprocess.run([sys.executable, "-m", "hiril.experiments.paper", "detector", "--out", str(tmp_path / "det"),
                        "--from-runs", str(runs / "hiril__0"), "--detector-checkpoints", "last.pt",
                        "--eval-scenarios", "0", "--detector-episodes", "2"], capture_output=True, text=True,
                       timeout=300)
    assert d.returncode == 0, d.stderr[-3000:]
    det = json.loads((tmp_path / "det" / "summary.json").read_text())
    assert det["steps"] > 0 and set(det["auroc"]) == {"du", "random (on the du steps)"}

    c = subprocess.run([sys.executable, "-m", "hiril.experiments.paper", "cost", "--out", str(tmp_path / "cost"),
                        "--cost-steps", "100", "--cost-rounds", "2", "--extra=--learning-starts 32"],
                       capture_output=True, text=True, timeout=600)
    assert c.returncode == 0, c.stderr[-3000:]
    cost = json.loads((tmp_path / "cost" / "summary.json").read_text())
    assert set(cost["s_per_200_steps"]) == {"hiril", "hula", "iarl", "td3"}
    assert all(len(v) == 2 and min(v) > 0 for v in cost["rounds"].values())
    assert "ratio to TD3" in (tmp_path / "cost" / "README.md").read_text()
