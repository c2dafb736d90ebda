"""The paper's experiments (§6.3-6.4 of the HiRIL paper), one command per figure.

    python -m hiril.experiments.paper FIGURE [--seeds 0 1] [--episodes 400] [--out DIR] [--parallel 2]

FIGURE is one of

* ``random``: the control the paper lacks: HiRIL as is beside HiRIL whose takeover moments are
  drawn at random (``--takeover-score random``) under the same budget and operator; training
  collisions, surviving distance, human share and S0-S5 greedy success side by side. The direct
  test of risk-aware intervention.
* ``fig5``: quality of the human: HiRIL, IARL, HULA with the ``expert``, ``erroneous`` and
  ``novice`` simulated operators; surviving distance on S1-S5 (bars) and the "50:50 line" scatter.
* ``fig6``: which uncertainty: ``--du-mode dual | epistemic | aleatoric``, each with a fixed tau
  (``--fig6-tau``, as the paper) and with the default budget (collisions at equal human share).
* ``fig7a``: the threshold sweep: fixed tau values and budget end values; intervention rate
  against training collision rate beside the paper's five points, with the Pareto front.
* ``fig7b``: step- and episode-based intervention rate per 50-episode interval of HiRIL runs
  that exist already (``--from-runs``, default the ``random`` figure's HiRIL runs): no training.
* ``fig8``: ablation: full HiRIL, w/o RD, w/o shaping, w/o BC; reward curves over seeds and the
  final S0-S5 greedy success.
* ``cost``: Table A3: seconds per 200 env steps of HiRIL, HULA, IARL and TD3, embedded, one torch
  thread, each measured in turn in one run on this machine, with the ratio to TD3.
* ``detector``: DU as a risk detector (not in the paper): over fresh rollouts of trained runs'
  checkpoints without a human, the AUROC of DU(s, a_RL) for "a collision or lane departure
  within k steps" against a random score and, given a TD3 run, TD3's twin-Q disagreement.

Each training figure trains its arms x seeds with ``hiril.experiments.compare`` (one process per
run, one torch thread each, ``--parallel`` at once; a run already marked TRAINED is not trained
again, one cut off resumes from its last checkpoint), evaluates them, and writes into ``--out``
(default docs/results/paper-FIGURE): README.md (the table, the command, date, machine, commit,
seeds and the deviations in force), summary.json, the figure's PNGs and commands.txt. Runs stay
under ``--runs-root`` (default runs/paper/FIGURE).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

from hiril.experiments.compare import CompareConfig, run_batch, summarise, to_markdown
from hiril.train.rundir import RunDir, code_version, machine

Figure = Literal["random", "fig5", "fig6", "fig7a", "fig7b", "fig8", "cost", "detector"]
TRAINING_FIGURES = ("random", "fig5", "fig6", "fig7a", "fig8")

# The paper's Fig. 7(a), §6.4: intervention rate (%) and collision rate (%) as the risk threshold falls.
PAPER_FIG7A = ((2.18, 34.0), (5.68, 28.6), (13.10, 14.1), (28.38, 1.2), (35.81, 0.3))
# The paper's Table A3: seconds per 200 env steps (CARLA, their GPU machine).
PAPER_TABLE_A3 = {"hiril": 6.50, "hula": 6.18, "iarl": 6.32, "td3": 6.08}

DEVIATIONS = (
    "threshold: the budget rule (human share 0.8 -> 0.1 over 30k steps) unless the figure says fixed; "
    "Eq. (23) as printed is `--threshold fixed` (docs/hiril.md)",
    "minimum hold of 10 steps per takeover (`--min-hold-steps 1` = the paper's per-step rule)",
    "bc_weight 100 with Q normalised by mean |Q| (TD3+BC), bounded risk difference (rd_scale), "
    "TQC target truncation (target_drop 2): docs/hiril.md lists each with its switch back",
    "SUMO S0-S5 with IDM traffic and simulated operators instead of CARLA and people (docs/scenarios.md)",
)

PAPER_RULE = "--lookahead-steps 0"
"""What every run of these pages gets before --extra: Eq. (23) on the risk score alone, as in the
paper, whatever hiril's default look-ahead (docs/hiril.md) is or becomes, so that the pages stay
comparable with each other; --extra="--lookahead-steps auto" asks for it."""


@dataclass(frozen=True)
class PaperConfig:
    """One of the paper's experiments (see the module docstring)."""

    figure: tyro.conf.Positional[Figure]
    """Which experiment (see above)."""
    seeds: tuple[int, ...] = (0, 1)
    """Seeds per arm (the paper uses four; two is the floor of these pages)."""
    episodes: int = 400
    """Training episodes per run (the paper's length)."""
    out: Path | None = None
    """Results page directory; None = docs/results/paper-FIGURE."""
    runs_root: Path | None = None
    """Run directories; None = runs/paper/FIGURE."""
    parallel: int = 2
    """Trainings at once (one torch thread each; on 2 cores, 2)."""
    eval_scenarios: str = "0-5"
    eval_episodes: int = 30
    operator: str = "expert"
    """The simulated operator of every arm that names none (fig5 names its own)."""
    runtime: Literal["embedded", "distributed"] = "embedded"
    """As hiril.experiments.compare: distributed trains each run with hiril.up (give --parallel 1)."""
    extra: str = ""
    """hiril.train arguments every run of the figure gets, as one string."""
    fig6_tau: float = 0.1
    """fig6, fixed-threshold arms: tau of Eq. (23) (docs/results/tau-sweep.md: 0.1 keeps dual's human
    share near the budget's; the paper gives no value)."""
    sweep_tau: tuple[float, ...] = (0.03, 0.1, 0.3, 1.0, 3.0)
    """fig7a: the fixed tau values."""
    sweep_budget: tuple[float, ...] = (0.03, 0.1, 0.2, 0.4)
    """fig7a: the budget rule's end values (human share after the decay)."""
    from_runs: tuple[Path, ...] = ()
    """fig7b, detector: run directories to read (default: the random figure's HiRIL runs)."""
    td3_runs: tuple[Path, ...] = ()
    """detector: TD3 run directories whose twin-Q disagreement is scored beside DU."""
    detector_checkpoints: tuple[str, ...] = ("ckpt_00100.pt", "last.pt")
    """detector: the checkpoints rolled out (an early one collides; the final one rarely does)."""
    detector_episodes: int = 10
    """detector: exploring rollouts per scenario and checkpoint."""
    horizons: tuple[int, ...] = (5, 10, 20)
    """detector: k of "a collision or lane departure within the next k steps"."""
    cost_steps: int = 1500
    """cost: timed env steps per algorithm (after learning starts), split over --cost-rounds."""
    cost_rounds: int = 3
    """cost: rounds over the four algorithms, the order reversed every other round; the median is reported."""

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ValueError("--seeds needs at least one seed")
        if self.episodes < 1 or self.parallel < 1 or self.eval_episodes < 1:
            raise ValueError(f"--episodes, --parallel, --eval-episodes must be >= 1, got "
                             f"{self.episodes}, {self.parallel}, {self.eval_episodes}")
        if self.cost_rounds < 1 or self.cost_steps < 1:
            raise ValueError(f"--cost-rounds and --cost-steps must be >= 1, got {self.cost_rounds}, {self.cost_steps}")
        if any(k < 1 for k in self.horizons):
            raise ValueError(f"--horizons are step counts >= 1, got {self.horizons}")

    @property
    def out_dir(self) -> Path:
        return self.out if self.out is not None else Path("docs/results") / f"paper-{self.figure}"

    @property
    def runs_dir(self) -> Path:
        return self.runs_root if self.runs_root is not None else Path("runs/paper") / self.figure


def arms(c: PaperConfig) -> tuple[str, ...]:
    """The figure's arms as hiril.experiments.compare ``--arms`` specs (NAME=ALGO[@OPERATOR] [ARGS])."""
    if c.figure == "random":
        return ("hiril=hiril", "random=hiril --takeover-score random")
    if c.figure == "fig5":
        ops = ("expert", "erroneous", "novice")
        return tuple(f"{a}-{op}={a}@{op}" for a in ("hiril", "iarl", "hula") for op in ops)
    if c.figure == "fig6":
        return tuple(spec for m in ("dual", "epistemic", "aleatoric") for spec in (
            f"{m}-fixed=hiril --du-mode {m} --threshold fixed --tau-risk {c.fig6_tau:g}",
            f"{m}-budget=hiril --du-mode {m}"))
    if c.figure == "fig7a":
        return (*(f"tau{t:g}=hiril --threshold fixed --tau-risk {t:g}" for t in c.sweep_tau),
                *(f"budget{b:g}=hiril --budget-end {b:g}" for b in c.sweep_budget))
    if c.figure == "fig8":
        return ("full=hiril", "no-rd=hiril --no-risk-difference", "no-shaping=hiril --no-shaping",
                "no-bc=hiril --no-bc")
    raise ValueError(f"{c.figure} trains nothing")


def compare_config(c: PaperConfig) -> CompareConfig:
    return CompareConfig(out=c.out_dir, arms=arms(c), seeds=c.seeds, episodes=c.episodes, operator=c.operator,
                         eval_scenarios=c.eval_scenarios, eval_episodes=c.eval_episodes, parallel=c.parallel,
                         runtime=c.runtime, runs_root=c.runs_dir, extra=f"{PAPER_RULE} {c.extra}".strip())


# ----------------------------------------------------------------------------- provenance
def provenance(argv: list[str]) -> dict:
    """Command, date, machine and commit for the page."""
    return {"command": "python -m hiril.experiments.paper " + shlex.join(argv),
            "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{machine()}, load {os.getloadavg()[0]:.1f}",
            "commit": code_version()}


def _header(title: str, prov: dict, c: PaperConfig, what: str) -> list[str]:
    written = f"Written {prov['date']} on {prov['machine']}, code at commit {prov['commit']}."
    if c.figure in TRAINING_FIGURES:
        written += (f" Seeds {', '.join(map(str, c.seeds))} ({len(c.seeds)} per arm; the paper uses four), "
                    f"{c.episodes} training episodes, greedy evaluation {c.eval_episodes} episodes per scenario. "
                    f"Runs: `{c.runs_dir}` (not in git).")
        written += (" Runtime: distributed (hiril.up per run)." if c.runtime == "distributed" else
                    " Runtime: embedded (hiril.train) only; the distributed runtime trains the same arms with "
                    "`--runtime distributed --parallel 1` and has not been run for this page.")
    return [f"# {title}", "", what, "", "```", prov["command"], "```", "", written, ""]


def _run_codes(cc: CompareConfig) -> list[str]:
    """Which code trained each run (its starts.jsonl), or where that was recorded otherwise."""
    lines = ["## The runs' code", "", "| run | trained by (starts.jsonl: code, time) |", "|---|---|"]
    for arm in cc.arm_list():
        for seed in cc.seeds:
            rd = RunDir(cc.runs_root / f"{arm.name}__{seed}")
            starts = rd.starts()
            lines.append(f"| {arm.name}__{seed} | " + ("; ".join(f"`{x['code']}` {x['time']}" for x in starts)
                                                      if starts else "not recorded (a run older than starts.jsonl)")
                         + " |")
    return [*lines, ""]


def _deviations() -> list[str]:
    return ["## Deviations in force", "", *(f"* {d}" for d in DEVIATIONS),
            f"* not in force: the look-ahead takeovers (`{PAPER_RULE}` is given to every run)", ""]


def _pct(ms) -> str:
    return f"{100 * ms[0]:.1f} ± {100 * ms[1]:.1f}%"


# ----------------------------------------------------------------------------- intervention curves (Fig. 7b)
def intervention_intervals(episodes: list[dict], width: int = 50) -> list[dict]:
    """Per interval of ``width`` episodes: the step-based rate (human steps / steps; its std over the
    interval's episodes, as the paper's Fig. 7b) and the episode-based rate (episodes with a takeover)."""
    out = []
    for lo in range(0, len(episodes), width):
        chunk = episodes[lo:lo + width]
        per_ep = np.array([e["human_steps"] / max(e["steps"], 1) for e in chunk])
        out.append({"first": lo, "last": lo + len(chunk) - 1,
                    "step_rate": sum(e["human_steps"] for e in chunk) / max(sum(e["steps"] for e in chunk), 1),
                    "step_rate_std": float(per_ep.std()),
                    "episode_rate": float(np.mean([e["human_steps"] > 0 for e in chunk]))})
    return out


def plot_intervention_intervals(curves: dict[str, list[list[dict]]], path: Path, title: str) -> Path:
    """curves: label -> per run the intervals of :func:`intervention_intervals`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for label, runs in curves.items():
        n = min(len(r) for r in runs)
        x = np.array([(iv["first"] + iv["last"] + 1) / 2 for iv in runs[0][:n]])
        step = np.array([[iv["step_rate"] for iv in r[:n]] for r in runs])
        step_sd = np.array([[iv["step_rate_std"] for iv in r[:n]] for r in runs]).mean(0)
        ep = np.array([[iv["episode_rate"] for iv in r[:n]] for r in runs])
        axes[0].errorbar(x, 100 * step.mean(0), yerr=100 * step_sd, marker="o", capsize=3, label=label)
        axes[1].plot(x, 100 * ep.mean(0), marker="s", label=label)
    axes[0].set_title("step-based (± std over the interval's episodes)")
    axes[1].set_title("episode-based")
    for ax in axes:
        ax.set_xlabel("training episode (50-episode intervals)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("human intervention rate (%)")
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- pages of the training figures
def _arm_table(s: dict, names: list[str] | None = None) -> list[str]:
    scen = list(next(iter(s["algos"].values()))["eval"])
    lines = ["| arm | training collisions | surviving distance (m) | human-driven steps | episodes with a takeover | "
             + " | ".join(f"S{k} success" for k in scen) + " | mean success |",
             "|---|---|---|---|---|" + "---|" * (len(scen) + 1)]
    for name in names or list(s["algos"]):
        r = s["algos"][name]
        t = r["train"]
        mean_succ = np.mean([v["success_rate"][0] for v in r["eval"].values()])
        lines.append(f"| {name} | {_pct(t['collision_rate'])} | {t['distance_m'][0]:.1f} ± {t['distance_m'][1]:.1f} | "
                     f"{_pct(t['step_intervention_rate'])} | {_pct(t['episode_intervention_rate'])} | "
                     + " | ".join(_pct(v["success_rate"]) for v in r["eval"].values()) + f" | {100 * mean_succ:.1f}% |")
    return lines


def _runs_of(c: CompareConfig, name: str) -> list[list[dict]]:
    return [RunDir(c.runs_root / f"{name}__{seed}").episodes() for seed in c.seeds]


def _plot_bars(s: dict, names: list[str], metrics: list[tuple[str, str]], path: Path, title: str,
               per_seed: dict[str, dict[str, list[float]]] | None = None) -> Path:
    """One panel per (training metric key, label): mean ± std over seeds per arm, seeds as dots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics), 3.4))
    axes = np.atleast_1d(axes)
    for ax, (key, label) in zip(axes, metrics):
        m = [100 * s["algos"][n]["train"][key][0] for n in names]
        sd = [100 * s["algos"][n]["train"][key][1] for n in names]
        ax.bar(range(len(names)), m, yerr=sd, capsize=4, color=[f"C{i}" for i in range(len(names))])
        if per_seed:
            for i, n in enumerate(names):
                ys = per_seed[n][key]
                ax.scatter([i] * len(ys), [100 * y for y in ys], color="k", s=12, zorder=3)
        ax.set_xticks(range(len(names)), names, rotation=20)
        ax.set_ylabel(label + " (%)")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _per_seed(c: CompareConfig, names: list[str]) -> dict[str, dict[str, list[float]]]:
    out = {}
    for n in names:
        runs = _runs_of(c, n)
        out[n] = {"collision_rate": [float(np.mean([e["collision"] for e in r])) for r in runs],
                  "step_intervention_rate": [sum(e["human_steps"] for e in r) / max(sum(e["steps"] for e in r), 1)
                                             for r in runs]}
    return out


def page_random(c: PaperConfig, s: dict, prov: dict) -> list[str]:
    cc = compare_config(c)
    names = ["hiril", "random"]
    per_seed = _per_seed(cc, names)
    _plot_bars(s, names, [("collision_rate", "training collision rate"),
                          ("step_intervention_rate", "human-driven steps")],
               c.out_dir / "random.png", "DU-chosen vs random takeovers, same budget", per_seed)
    plot_intervention_intervals({n: [intervention_intervals(r) for r in _runs_of(cc, n)] for n in names},
                                c.out_dir / "interventions.png", "human share per 50 episodes")
    h, r = s["algos"]["hiril"], s["algos"]["random"]
    dcoll = 100 * (r["train"]["collision_rate"][0] - h["train"]["collision_rate"][0])
    # Who drove when a training episode ended in a collision, and how late collisions still came.
    who = {}
    for n in names:
        runs = _runs_of(cc, n)
        col = [e for run in runs for e in run if e["collision"]]
        who[n] = (sum(not e.get("extra", {}).get("human_at_end", False) for e in col), len(col),
                  max((e["episode"] for e in col), default=-1))
    mean_succ = {n: 100 * np.mean([v["success_rate"][0] for v in s["algos"][n]["eval"].values()]) for n in names}
    lines = _header("Risk-aware or random takeovers: the control the paper lacks", prov, c,
                    "HiRIL as is (takeover when DU(s, a_RL) > tau, Eq. 23) beside the same method whose takeover "
                    "moments are drawn at random (`--takeover-score random`: u ~ U(0, 1) > tau), with the same "
                    "budget rule, the same expert operator, the same seeds. DU is still computed and used for "
                    "the Eq. (28) priority in both arms; only *when* the operator drives differs.")
    lines += ["## Result", "", *_arm_table(s, names), "",
              f"Training collisions, random minus DU: {dcoll:+.1f} points "
              f"(per seed DU {', '.join(f'{100 * x:.1f}%' for x in per_seed['hiril']['collision_rate'])}; random "
              f"{', '.join(f'{100 * x:.1f}%' for x in per_seed['random']['collision_rate'])}). The human share is set "
              "by the budget in both arms (table), so this is collisions at equal human time.", "",
              "Training collisions by who was driving (all seeds): " + "; ".join(
                  f"{n}: {w[0]} of {w[1]} with the policy driving, the last in episode {w[2]}" for n, w in who.items())
              + ".", "",
              "Greedy test success, mean over the scenarios: "
              + ", ".join(f"{n} {v:.1f}%" for n, v in mean_succ.items())
              + f" (S1-S5 unseen in training; {c.eval_episodes} episodes per scenario and seed).", "",
              "![random vs DU](random.png)", "", "![human share](interventions.png)", "",
              "![training](training.png)", "", "![eval](eval_success.png)", ""]
    return lines


def page_fig5(c: PaperConfig, s: dict, prov: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos, ops = ("hiril", "iarl", "hula"), ("expert", "erroneous", "novice")
    scen = [k for k in next(iter(s["algos"].values()))["eval"] if k != "0"]
    dist = {(a, o): [s["algos"][f"{a}-{o}"]["eval"][k]["mean_distance_m"] for k in scen] for a in algos for o in ops}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4), sharey=True)
    w = 0.27
    for ax, a in zip(axes, algos):
        for j, o in enumerate(ops):
            ax.bar(np.arange(len(scen)) + j * w, [d[0] for d in dist[(a, o)]], w, yerr=[d[1] for d in dist[(a, o)]],
                   capsize=2, label=o)
        ax.set_xticks(np.arange(len(scen)) + w, [f"S{k}" for k in scen])
        ax.set_title(a)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("mean surviving distance (m)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(c.out_dir / "fig5_bars.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(8, 4), sharey=True)
    for ax, o in zip(axes, ("erroneous", "novice")):
        for i, a in enumerate(algos):
            x = [d[0] for d in dist[(a, "expert")]]
            y = [d[0] for d in dist[(a, o)]]
            ax.scatter(x, y, color=f"C{i}", label=a)
        top = max(max(d[0] for d in v) for v in dist.values()) * 1.05 + 1
        ax.plot([0, top], [0, top], "k--", lw=1, label="50:50 line")
        ax.set_xlabel("surviving distance, stationary (expert) (m)")
        ax.set_title(f"non-stationary: {o}")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("surviving distance, non-stationary (m)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(c.out_dir / "fig5_scatter.png", dpi=110)
    plt.close(fig)
    lines = _header("Fig. 5: quality of the human", prov, c,
                    "HiRIL, IARL and HULA trained with the expert (stationary), erroneous and novice (non-stationary) "
                    "simulated operators (docs/operators.md); greedy surviving distance on S1-S5.")
    lines += ["## Surviving distance (m), mean ± std over seeds", "",
              "| algo | operator | " + " | ".join(f"S{k}" for k in scen) + " | mean | drop vs expert |",
              "|---|---|" + "---|" * (len(scen) + 2)]
    for a in algos:
        base = np.mean([d[0] for d in dist[(a, "expert")]])
        for o in ops:
            m = np.mean([d[0] for d in dist[(a, o)]])
            lines.append(f"| {a} | {o} | " + " | ".join(f"{d[0]:.1f} ± {d[1]:.1f}" for d in dist[(a, o)])
                         + f" | {m:.1f} | {100 * (m - base) / max(base, 1e-9):+.1f}% |")
    lines += ["", "The paper (Fig. 5): HiRIL changes least with the operator's quality; IARL, which clones every "
              "human action, suffers most; all three handle occasional errors better than inexperience.", "",
              "![bars](fig5_bars.png)", "", "![50:50](fig5_scatter.png)", "", "## All arms", "", *_arm_table(s), ""]
    return lines


def page_fig6(c: PaperConfig, s: dict, prov: dict) -> list[str]:
    cc = compare_config(c)
    lines = _header("Fig. 6: which uncertainty", prov, c,
                    "HiRIL with the dual DU of Eq. (16-20), epistemic only and aleatoric only. With a fixed tau "
                    f"(`--threshold fixed --tau-risk {c.fig6_tau:g}`, as the paper) the intervention rate is the "
                    "outcome; with the default budget threshold it is set by the budget, and the comparison is "
                    "collisions at equal human share.")
    for rule in ("fixed", "budget"):
        names = [f"{m}-{rule}" for m in ("dual", "epistemic", "aleatoric")]
        _plot_bars(s, names, [("collision_rate", "training collision rate"),
                              ("step_intervention_rate", "intervention rate (steps)")],
                   c.out_dir / f"fig6_{rule}.png", f"DU mode, {rule} threshold", _per_seed(cc, names))
        lines += [f"## {rule} threshold", "", *_arm_table(s, names), "", f"![{rule}](fig6_{rule}.png)", ""]
    lines += ["The paper (Fig. 6, no numbers printed): removing either uncertainty raises collisions and lowers the "
              "intervention rate.", "",
              "Read the fixed-threshold arms with care: dual = epistemic + aleatoric exactly (hiril/risk.py, the law "
              "of total variance), so at one tau a single mode's score is never above dual's (up to the epistemic "
              "estimate's noise below 0) and crosses tau less often by construction; a lower intervention rate there "
              "says little about risk estimation. The budget arms hold the human share equal, so their collision "
              "rates compare the modes' choice of *when* to take over.", ""]
    return lines


def pareto_front(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points no other point beats on both intervention rate and collision rate (lower is better)."""
    front = [p for p in points if not any(q[0] <= p[0] and q[1] <= p[1] and q != p for q in points)]
    return sorted(front)


def page_fig7a(c: PaperConfig, s: dict, prov: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = {n: (100 * r["train"]["step_intervention_rate"][0], 100 * r["train"]["collision_rate"][0],
               100 * r["train"]["step_intervention_rate"][1], 100 * r["train"]["collision_rate"][1])
           for n, r in s["algos"].items()}
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for kind, marker in (("tau", "o"), ("budget", "s")):
        sel = {n: p for n, p in pts.items() if n.startswith(kind)}
        ax.errorbar([p[0] for p in sel.values()], [p[1] for p in sel.values()], xerr=[p[2] for p in sel.values()],
                    yerr=[p[3] for p in sel.values()], fmt=marker, capsize=3,
                    label="ours, fixed tau" if kind == "tau" else "ours, budget end")
        for n, p in sel.items():
            ax.annotate(n, (p[0], p[1]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    front = pareto_front([(p[0], p[1]) for p in pts.values()])
    ax.plot([p[0] for p in front], [p[1] for p in front], "k-", lw=1, alpha=0.6, label="our Pareto front")
    ax.plot([p[0] for p in PAPER_FIG7A], [p[1] for p in PAPER_FIG7A], "r^--", label="paper (CARLA)")
    ax.set_xlabel("intervention rate (% of training steps)")
    ax.set_ylabel("training collision rate (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(c.out_dir / "fig7a.png", dpi=110)
    plt.close(fig)
    lines = _header("Fig. 7(a): intervention rate against collision rate", prov, c,
                    "HiRIL at fixed thresholds (`--threshold fixed --tau-risk T`) and at budget end values "
                    "(`--budget-end B`); each point is one arm's training intervention rate and collision rate, "
                    "mean ± std over seeds.")
    lines += ["| arm | intervention rate (%) | collision rate (%) | on our Pareto front |", "|---|---|---|---|"]
    for n, p in pts.items():
        lines.append(f"| {n} | {p[0]:.1f} ± {p[2]:.1f} | {p[1]:.1f} ± {p[3]:.1f} | "
                     f"{'yes' if (p[0], p[1]) in front else ''} |")
    lines += ["", "The paper's five points: " + ", ".join(f"({x}%, {y}%)" for x, y in PAPER_FIG7A) + ".", "",
              "![fig7a](fig7a.png)", "", "## All arms", "", *_arm_table(s), ""]
    return lines


def page_fig8(c: PaperConfig, s: dict, prov: dict) -> list[str]:
    lines = _header("Fig. 8: ablation", prov, c,
                    "Full HiRIL, without the risk-difference priority (`--no-risk-difference`, Eq. 28), without "
                    "onset shaping (`--no-shaping`, Eq. 25) and without behaviour cloning (`--no-bc`, Eq. 32). "
                    "training.png is the figure: reward curves, mean ± std over seeds.")
    lines += [*_arm_table(s), "",
              "The paper (Fig. 8): removing imitation or shaping costs much; removing RD costs little.", "",
              "![training](training.png)", "", "![eval](eval_success.png)", ""]
    return lines


PAGES = {"random": page_random, "fig5": page_fig5, "fig6": page_fig6, "fig7a": page_fig7a, "fig8": page_fig8}


def run_training_figure(c: PaperConfig, argv: list[str]) -> dict:
    cc = compare_config(c)
    run_batch(cc)
    s = summarise(cc)
    (c.out_dir / "summary.md").write_text(to_markdown(s, cc))
    prov = provenance(argv)
    lines = PAGES[c.figure](c, s, prov) + _run_codes(cc) + _deviations() + [
        "Also here: summary.md / summary.json (every number of the table), commands.txt (each run's command).", ""]
    (c.out_dir / "README.md").write_text("\n".join(lines))
    return s


# ----------------------------------------------------------------------------- fig7b
def _default_runs(c: PaperConfig) -> list[Path]:
    if c.from_runs:
        return list(c.from_runs)
    root = Path("runs/paper/random")
    return [root / f"hiril__{s}" for s in c.seeds]


def run_fig7b(c: PaperConfig, argv: list[str]) -> dict:
    runs = _default_runs(c)
    missing = [str(r) for r in runs if not (r / "episodes.jsonl").exists()]
    if missing:
        raise FileNotFoundError(f"fig7b reads finished runs; no episodes.jsonl in {', '.join(missing)} "
                                "(train them first, e.g. `python -m hiril.experiments.paper random`, "
                                "or give --from-runs)")
    per_run = {str(r): intervention_intervals(RunDir(r).episodes()) for r in runs}
    c.out_dir.mkdir(parents=True, exist_ok=True)
    plot_intervention_intervals({Path(r).name: [v] for r, v in per_run.items()}, c.out_dir / "fig7b.png",
                                f"HiRIL, {len(runs)} runs: human intervention rate over training")
    prov = provenance(argv)
    n = min(len(v) for v in per_run.values())
    lines = _header("Fig. 7(b): human intervention over training", prov, c,
                    "Step-based (human-driven steps / steps) and episode-based (episodes with a takeover) "
                    "intervention rate per 50-episode interval, from runs trained already: "
                    + ", ".join(f"`{r}`" for r in runs) + ".")
    lines += ["| episodes | " + " | ".join(f"step-based {Path(r).name}" for r in per_run) + " | "
              + " | ".join(f"episode-based {Path(r).name}" for r in per_run) + " |",
              "|---|" + "---|" * (2 * len(per_run))]
    for i in range(n):
        first = next(iter(per_run.values()))[i]
        lines.append(f"| {first['first']}-{first['last']} | "
                     + " | ".join(f"{100 * v[i]['step_rate']:.1f} ± {100 * v[i]['step_rate_std']:.1f}%"
                                  for v in per_run.values()) + " | "
                     + " | ".join(f"{100 * v[i]['episode_rate']:.0f}%" for v in per_run.values()) + " |")
    last = [v[n - 1] for v in per_run.values()]
    lines += ["", "With the budget threshold (the default) the step-based rate follows the budget (0.8 -> 0.1 of the "
              "steps over 30k steps) by construction; in the paper it falls because a fixed tau is crossed less often "
              "as the policy gets safer. In the last interval "
              + ", ".join(f"{100 * iv['episode_rate']:.0f}%" for iv in last)
              + " of the episodes still had a takeover: a budget spends its share of the steps in every episode "
              "whether or not the policy needs it, where the paper's episode-based rate falls too. "
              "With `--threshold fixed` the step- and episode-based rates are outcomes, as in the paper.", "",
              "![fig7b](fig7b.png)", "", *_deviations()]
    (c.out_dir / "README.md").write_text("\n".join(lines))
    out = {"runs": per_run, "provenance": prov}
    (c.out_dir / "summary.json").write_text(json.dumps(out, indent=2))
    return out


# ----------------------------------------------------------------------------- cost (Table A3)
def run_cost(c: PaperConfig, argv: list[str]) -> dict:
    """Each algorithm in its own process (one SUMO per process), in turn, --cost-rounds times; the median."""
    from tqdm.auto import tqdm

    from hiril.experiments import cost

    algos = ("hiril", "hula", "iarl", "td3")
    per_round: dict[str, list[float]] = {a: [] for a in algos}
    steps_per_episode: dict[str, list[float]] = {a: [] for a in algos}
    half = max(c.cost_steps // c.cost_rounds, 200)
    order = [a for rnd in range(c.cost_rounds) for a in (algos if rnd % 2 == 0 else algos[::-1])]
    for a in tqdm(order, unit="probe"):  # every other round reversed: drift in the machine's load hits all alike
        proc = subprocess.run([sys.executable, "-m", "hiril.experiments.cost", "--algo", a, "--steps", str(half),
                               "--seed", str(c.seeds[0]), *shlex.split(PAPER_RULE), *shlex.split(c.extra)],
                              capture_output=True, text=True, timeout=3600)
        if proc.returncode != 0:
            raise RuntimeError(f"cost probe of {a} failed: {proc.stderr[-2000:]}")
        probe = json.loads(proc.stdout.strip().splitlines()[-1])
        per_round[a].append(probe["s_per_200_steps"])
        steps_per_episode[a].append(probe["steps"] / max(probe["episodes"], 1))
    table = {a: float(np.median(v)) for a, v in per_round.items()}
    prov = provenance(argv)
    c.out_dir.mkdir(parents=True, exist_ok=True)
    lines = _header("Table A3: computational cost", prov, c,
                    f"Seconds per 200 env steps (SUMO step, the policy, the risk gate, the operator and one update "
                    f"per step, i.e. hiril.train's loop), embedded, one torch thread, after learning starts; "
                    f"{half} timed steps per algorithm and round, {c.cost_rounds} rounds in turn (every other one "
                    "reversed), the median. "
                    f"Probe: `python -m hiril.experiments.cost --algo A --steps {half}` ({cost.__name__}).")
    lines += ["| algo | s / 200 steps (ours) | ratio to TD3 (ours) | rounds | steps per episode | paper s / 200 steps "
              "| paper ratio |", "|---|---|---|---|---|---|---|"]
    for a in algos:
        lines.append(f"| {a} | {table[a]:.2f} | {table[a] / table['td3']:.2f} | "
                     f"{', '.join(f'{x:.2f}' for x in per_round[a])} | {np.mean(steps_per_episode[a]):.0f} | "
                     f"{PAPER_TABLE_A3[a]:.2f} | {PAPER_TABLE_A3[a] / PAPER_TABLE_A3['td3']:.2f} |")
    lines += ["", "The paper's seconds are CARLA on their GPU machine, ours SUMO on this CPU: compare the ratios. "
              "Each figure is the whole loop early in training (right after learning starts), so an algorithm whose "
              "episodes end sooner (TD3 collides more: fewer steps per episode) also pays more episode starts "
              "(SUMO reset, operator and view reset, episode bookkeeping). The update alone is bench/biqn.py's "
              "figure (docs/benchmarks.md).", ""]
    noise = max(max(v) / min(v) - 1 for v in per_round.values())
    gaps = max(abs(table[a] / table["td3"] - 1) for a in algos)
    if noise > gaps:
        lines += [f"**Not resolved on this machine:** one algorithm's rounds differ by up to {100 * noise:.0f}% "
                  f"(max / min), more than the largest difference between algorithms ({100 * gaps:.0f}%), so this "
                  "table does not rank them; run it longer (`--cost-steps`, `--cost-rounds`) on a quiet machine.", ""]
    (c.out_dir / "README.md").write_text("\n".join(lines))
    out = {"s_per_200_steps": table, "rounds": per_round, "steps_per_episode": steps_per_episode,
           "paper": PAPER_TABLE_A3, "provenance": prov}
    (c.out_dir / "summary.json").write_text(json.dumps(out, indent=2))
    print(json.dumps({"ratio_to_td3": {a: round(table[a] / table["td3"], 3) for a in algos}}))
    return out


# ----------------------------------------------------------------------------- detector
def run_detector(c: PaperConfig, argv: list[str]) -> dict:
    from hiril.experiments import detector

    runs = _default_runs(c)
    rows = detector.collect(runs, list(c.td3_runs), c.detector_checkpoints, c.eval_scenarios, c.detector_episodes,
                            seed=c.seeds[0])
    c.out_dir.mkdir(parents=True, exist_ok=True)
    result = detector.score(rows, c.horizons, seed=c.seeds[0])
    detector.plot_reliability(rows, c.horizons, c.out_dir / "reliability.png")
    prov = provenance(argv)
    lines = _header("DU as a risk detector (not in the paper)", prov, c,
                    "Exploring rollouts (Eq. 21 noise at the checkpoint's own std, no human) of "
                    + ", ".join(f"`{r}`" for r in runs) + f" at checkpoints {', '.join(c.detector_checkpoints)}, "
                    f"{c.detector_episodes} episodes per scenario {c.eval_scenarios}; at each step DU(s, a_RL) of "
                    "the checkpoint's critic. Label: a collision or lane departure within the next k steps. "
                    "AUROC 0.5 = no better than chance.")
    lines += ["| score | " + " | ".join(f"AUROC k={k}" for k in c.horizons) + " |", "|---|" + "---|" * len(c.horizons)]
    for name, per_k in result["auroc"].items():
        lines.append(f"| {name} | " + " | ".join(f"{per_k[str(k)]:.3f}" for k in c.horizons) + " |")
    lines += ["", f"Steps scored: {result['steps']}, events (collision or lane departure): {result['events']}; "
              f"steps labelled positive: {', '.join(f'{k}: {v}' for k, v in result['positives'].items())}.", "",
              "![reliability](reliability.png)", ""]
    (c.out_dir / "README.md").write_text("\n".join(lines))
    result["provenance"] = prov
    (c.out_dir / "summary.json").write_text(json.dumps(result, indent=2))
    return result


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    c = tyro.cli(PaperConfig, args=argv, description=__doc__)
    c.out_dir.mkdir(parents=True, exist_ok=True)
    if c.figure in TRAINING_FIGURES:
        run_training_figure(c, argv)
    elif c.figure == "fig7b":
        run_fig7b(c, argv)
    elif c.figure == "cost":
        run_cost(c, argv)
    else:
        run_detector(c, argv)
    print(f"results page: {c.out_dir / 'README.md'}")


if __name__ == "__main__":
    main()
