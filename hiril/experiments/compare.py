"""Paper-style comparison: train several algorithms x seeds on S0, evaluate on test scenarios.

    python -m hiril.experiments.compare --algos hiril td3 --seeds 0 1 --episodes 400 \
        --eval-scenarios 0-5 --eval-episodes 30 --out docs/results/s0-hiril-vs-td3 [--extra="--min-hold-steps 5"]
    python -m hiril.experiments.compare --arms "hiril=hiril" "random=hiril --takeover-score random" ...

An *arm* is one row of the comparison: a name (its run directories are ``NAME__SEED``), an
algorithm, optionally its own operator and its own training arguments. ``--algos a b`` is
the arms ``a=a b=b``; ``--arms "NAME=ALGO[@OPERATOR] [ARGS...]" ...`` gives them one by one
(hiril.experiments.paper builds its figures from arms).

Runs up to ``--parallel`` trainings at once (separate processes: one libsumo env per
process), then ``hiril.evaluate`` on each run, and writes into ``--out``:

* ``summary.md`` / ``summary.json``: per algorithm (mean ± std over seeds) training reward,
  surviving distance, collision rate, step- and episode-based intervention rates over all
  training episodes, and greedy success / collision / distance per test scenario;
* ``training.png``: the Fig. 3-style curves (mean ± std over seeds);
* ``eval_success.png``: success per scenario and algorithm (Fig. 4-style);
* with ``--control-noise 0.05``: the final policies once more on the unseen scenarios with
  that control noise (paper §6.3, Table 1: success and surviving distance, mean over the
  scenarios ± std over seeds);
* the exact commands run (``commands.txt``); run directories and job logs stay under ``--runs-root``.

``--runtime distributed --parallel 1`` trains each run with the whole stack instead
(``hiril.up --episodes``: simulator workers, gate, learner, simulated stations over Zenoh);
the method, its defaults and the run directories are the same, so the rest is unchanged.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from hiril.train.plots import plot_eval_curves, plot_training_curves
from hiril.train.rundir import RunDir


@dataclass(frozen=True)
class Arm:
    """One row of a comparison: trained as ``ALGO`` with ``--operator OPERATOR`` and ``ARGS``."""

    name: str
    algo: str
    operator: str | None = None
    """None: the comparison's --operator."""
    args: tuple[str, ...] = ()
    """hiril.train (embedded) / hiril.up (distributed) arguments, after the comparison's --extra."""

    @classmethod
    def parse(cls, spec: str) -> Arm:
        """``NAME=ALGO[@OPERATOR] [ARGS...]``, e.g. ``"random=hiril --takeover-score random"``."""
        from typing import get_args

        from hiril.agents.options import Algo

        ALGOS = get_args(Algo)  # noqa: N806
        head, *args = shlex.split(spec)
        name, sep, rest = head.partition("=")
        algo, _, operator = rest.partition("@")
        if not sep or not name or "__" in name or "/" in name or algo not in ALGOS:
            raise ValueError(f"an arm is NAME=ALGO[@OPERATOR] [ARGS...] with ALGO one of {', '.join(ALGOS)} and a "
                             f"NAME without '__' or '/', got {spec!r}")
        return cls(name, algo, operator or None, tuple(args))


@dataclass(frozen=True)
class CompareConfig:
    """Train algos x seeds, evaluate, summarise."""

    out: Path
    """Directory for summary.md/json, plots and commands.txt."""
    algos: tuple[str, ...] = ("hiril", "td3")
    seeds: tuple[int, ...] = (0, 1)
    scenario: str = "0"
    """Training scenario."""
    episodes: int = 400
    operator: str = "expert"
    eval_scenarios: str = "0-5"
    eval_episodes: int = 30
    control_noise: float = 0.0
    """> 0: also evaluate every final policy on the eval scenarios except S0 with this control noise
    (fraction of the control range; paper §6.3: 0.05). 0 = no such evaluation."""
    parallel: int = 2
    """Trainings run at once (each with --threads 1; distributed: give 1, a stack uses every core)."""
    runtime: Literal["embedded", "distributed"] = "embedded"
    """Train with hiril.train (embedded) or with the whole stack, hiril.up --episodes (distributed:
    --workers simulator workers, --stations simulated stations of --operator); the same method and
    defaults, the same run directories, evaluated alike."""
    reference: Path | None = None
    """A summary.json of an earlier comparison (e.g. the embedded reference) to put beside this one's
    in summary.json (``reference``) and summary.md, for the algorithms both have."""
    workers: int = 2
    """Distributed runtime: simulator workers per training."""
    stations: int = 2
    """Distributed runtime: simulated operator stations per training."""
    runs_root: Path = Path("runs/compare")
    extra: str = ""
    """Extra hiril.train arguments as one string, e.g. --extra="--min-hold-steps 5 --tau-risk 0.2"
    (every training otherwise takes hiril.train's defaults)."""
    arms: tuple[str, ...] = ()
    """Rows "NAME=ALGO[@OPERATOR] [ARGS...]" in place of --algos, e.g. "random=hiril --takeover-score random"
    or "novice=hula@novice" (ARGS come after --extra)."""

    def __post_init__(self) -> None:  # fail before hours of training, not after
        names = [a.name for a in self.arm_list()]
        if len(set(names)) != len(names):
            raise ValueError(f"arm names must differ (they name the run directories), got {names}")
        if self.runtime == "distributed" and (self.operator == "none" or self.workers < 1 or self.stations < 1):
            raise ValueError("--runtime distributed needs --workers >= 1, --stations >= 1 and an --operator model "
                             f"(expert, erroneous, novice), got {self.workers}, {self.stations}, {self.operator!r}")
        if not 0.0 <= self.control_noise <= 1.0:
            raise ValueError(f"control_noise is a fraction of the control range in [0, 1] (paper: 0.05), "
                             f"got {self.control_noise}")
        if self.control_noise > 0:
            _unseen(self)

    def arm_list(self) -> list[Arm]:
        """The rows: --arms, else one arm per --algos entry (named after it)."""
        if self.arms:
            return [Arm.parse(x) for x in self.arms]
        return [Arm(a, a) for a in self.algos]


def scenario_label(name: str) -> str:
    """How a results page names a scenario: S0-S5 for the paper's (given as 0-5), C1 for c1."""
    return f"S{name}" if str(name).isdigit() else str(name).upper()


def _train_cmd(c: CompareConfig, arm: Arm, seed: int, fresh: bool = False) -> list[str]:
    """The command that trains (arm, seed): from scratch, or (embedded, not ``fresh``) the resume of a
    run that has a checkpoint. commands.txt lists the ``fresh`` ones: what made each run."""
    job = f"{arm.name}__{seed}"
    run = c.runs_root / job
    operator = arm.operator or c.operator
    if c.runtime == "embedded" and not fresh and (run / "checkpoints" / "last.pt").exists():  # cut off: go on
        return [sys.executable, "-m", "hiril.train", "--resume", str(run), "--episodes", str(c.episodes),
                "--threads", "1", "--no-progress"]
    if c.runtime == "distributed":  # a learner restarted on its run directory goes on from its checkpoint
        return [sys.executable, "-m", "hiril.up", "--algo", arm.algo, "--seed", str(seed), "--scenario", c.scenario,
                "--episodes", str(c.episodes), "--workers", str(c.workers), "--operators", str(c.stations),
                "--model", operator, "--run", job.replace("__", "-").replace("_", "-"),
                "--listen", f"tcp/127.0.0.1:{_free_port()}", "--run-dir", str(run), *shlex.split(c.extra), *arm.args]
    return [sys.executable, "-m", "hiril.train", "--algo", arm.algo, "--seed", str(seed), "--scenario", c.scenario,
            "--episodes", str(c.episodes), "--operator", operator, "--threads", "1",
            "--run-dir", str(run), "--no-progress", *shlex.split(c.extra), *arm.args]


def _done_mark(c: CompareConfig, arm: str, seed: int) -> Path:
    """Written when the training of (arm, seed) has finished: a batch run again skips it, and one cut
    off mid-training resumes it from its last checkpoint (:func:`_train_cmd`)."""
    return c.runs_root / f"{arm}__{seed}" / "TRAINED"


def _eval_out(cmd: list[str]) -> Path:
    """The JSON an evaluation command writes (hiril.evaluate's --out, else its default name)."""
    if "--out" in cmd:
        return Path(cmd[cmd.index("--out") + 1])
    run = Path(cmd[cmd.index("--run") + 1])
    if "--control-noise" in cmd:
        return run / f"eval_noise{float(cmd[cmd.index('--control-noise') + 1]):g}.json"
    return run / "eval.json"


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _eval_cmd(c: CompareConfig, arm: str, seed: int, checkpoint: str = "last.pt", noise: float = 0.0) -> list[str]:
    """hiril.evaluate of the final policy (eval.json), of checkpoints/best.pt (eval_best.json), or of the
    final policy under control noise on the unseen scenarios (eval_noise{std}.json)."""
    run = c.runs_root / f"{arm}__{seed}"
    scenarios = c.eval_scenarios if noise == 0 else _unseen(c)
    cmd = [sys.executable, "-m", "hiril.evaluate", "--run", str(run), "--scenarios", scenarios,
           "--episodes", str(c.eval_episodes), "--no-progress"]
    if checkpoint != "last.pt":
        cmd += ["--checkpoint", checkpoint, "--out", str(run / f"eval_{Path(checkpoint).stem}.json")]
    if noise > 0:
        cmd += ["--control-noise", f"{noise:g}"]
    return cmd


def _unseen(c: CompareConfig) -> str:
    """The eval scenarios without the training scenario, as hiril.evaluate's --scenarios list."""
    from hiril.train.evaluate import parse_scenarios

    rest = [s for s in parse_scenarios(c.eval_scenarios) if s != c.scenario]
    if not rest:
        raise ValueError(f"--control-noise needs an eval scenario other than the training scenario {c.scenario!r}, "
                         f"got --eval-scenarios {c.eval_scenarios!r}")
    return ",".join(rest)


def _set_aside_if_cut_before_checkpoint(c: CompareConfig, job: str) -> Path | None:
    """An embedded run directory that a cut-off batch left with no ``checkpoints/last.pt`` (cut before
    its first checkpoint) can be neither resumed nor trained into (hiril.train refuses a non-empty run
    directory): it is renamed to ``JOB.cut-N`` beside it (kept, not deleted) and the run starts anew.
    Returns the new path, or None when there was nothing to set aside."""
    run = c.runs_root / job
    if c.runtime != "embedded" or not run.is_dir() or not any(run.iterdir()) \
            or (run / "checkpoints" / "last.pt").exists():
        return None
    n = 1
    while (aside := run.with_name(f"{job}.cut-{n}")).exists():
        n += 1
    run.rename(aside)
    print(f"{run} was cut off before its first checkpoint: kept as {aside}, trained anew")
    return aside


def _run_all(cmds: list[list[str]], parallel: int, log_dir: Path, phase: str,
             done: list[Path] | None = None, names: list[str] | None = None) -> None:
    """Run ``cmds``, ``parallel`` at a time; ``done[i]`` (if given) is touched when command i succeeds.
    Command i logs to ``log_dir/PHASE-NAME.log`` (``names[i]``, else its number), appended to, so a
    batch run again keeps the logs of the earlier tries. When a command fails, no new one starts;
    those still running finish (and are marked done) before the error is raised, so no process is
    left training behind a batch that stopped."""
    from tqdm.auto import tqdm

    marks = dict(zip(map(id, cmds), done)) if done is not None else {}
    labels = names if names is not None else [f"{i + 1:02d}" for i in range(len(cmds))]
    log_paths = {id(cmd): log_dir / f"{phase}-{label}.log" for cmd, label in zip(cmds, labels)}

    pending = list(cmds)
    running: list[tuple[subprocess.Popen, list[str]]] = []
    failed: list[str] = []
    with tqdm(total=len(cmds), unit="job") as bar:
        while (pending and not failed) or running:
            while pending and not failed and len(running) < parallel:
                cmd = pending.pop(0)
                with open(log_paths[id(cmd)], "a") as log:
                    log.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S %Z')}: {shlex.join(cmd)}\n")
                    log.flush()
                    running.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), cmd))
            time.sleep(1.0)
            for p, cmd in list(running):
                if p.poll() is not None:
                    running.remove((p, cmd))
                    bar.update(1)
                    if p.returncode != 0:
                        failed.append(f"({p.returncode}) {shlex.join(cmd)}: see {log_paths[id(cmd)]}")
                        if running:
                            print(f"a job failed; waiting for the {len(running)} still running to finish")
                    elif id(cmd) in marks:
                        marks[id(cmd)].touch()
    if failed:
        raise RuntimeError(f"{len(failed)} job(s) failed, {len(pending)} not started: " + "; ".join(failed))


def _mean_std(xs: list[float]) -> tuple[float, float]:
    a = np.asarray(xs, dtype=float)
    return float(a.mean()), float(a.std())


def summarise(c: CompareConfig) -> dict:
    out: dict = {"config": {k: (str(v) if isinstance(v, Path) else v) for k, v in c.__dict__.items()}, "algos": {}}
    curves, val_curves = {}, {}
    for arm in c.arm_list():
        algo = arm.name
        per_seed, evals, best, val = [], [], [], []
        for seed in c.seeds:
            rd = RunDir(c.runs_root / f"{algo}__{seed}")
            eps = rd.episodes()
            per_seed.append(eps)
            ev = json.loads((rd.path / "eval.json").read_text())["scenarios"]
            evals.append(ev)
            best_path = rd.path / "eval_best.json"
            if best_path.exists():
                best.append(json.loads(best_path.read_text()))
            val.append(rd.evals())
        curves[algo] = per_seed
        val_curves[algo] = val
        train = {
            "reward": _mean_std([np.mean([e["reward"] for e in s]) for s in per_seed]),
            "distance_m": _mean_std([np.mean([e["distance_m"] for e in s]) for s in per_seed]),
            "collision_rate": _mean_std([np.mean([e["collision"] for e in s]) for s in per_seed]),
            "success_rate": _mean_std([np.mean([e["success"] for e in s]) for s in per_seed]),
            "step_intervention_rate": _mean_std([sum(e["human_steps"] for e in s) / sum(e["steps"] for e in s)
                                                 for s in per_seed]),
            "episode_intervention_rate": _mean_std([np.mean([e["takeovers"] > 0 for e in s]) for s in per_seed]),
        }
        scen = {}
        for name in evals[0]:
            scen[name] = {k: _mean_std([ev[name][k] for ev in evals])
                          for k in ("success_rate", "collision_rate", "mean_distance_m")}
        spec = {"algo": arm.algo, "operator": arm.operator or c.operator, "args": list(arm.args)}
        out["algos"][algo] = {"train": train, "eval": scen, "arm": spec}
        if len(best) == len(c.seeds):  # checkpoints/best.pt: chosen on the training scenario's validation seeds
            out["algos"][algo]["eval_best"] = {
                name: {k: _mean_std([b["scenarios"][name][k] for b in best])
                       for k in ("success_rate", "collision_rate", "mean_distance_m")} for name in best[0]["scenarios"]}
            out["algos"][algo]["best_episode"] = [int(b.get("checkpoint_episode", -1)) for b in best]
        noisy = _noise_evals(c, algo)
        if noisy:
            out["algos"][algo]["eval_noise"] = noisy
    if c.reference is not None:
        ref = json.loads(Path(c.reference).read_text())
        out["reference"] = {"summary": str(c.reference), "config": ref.get("config", {}),
                            "algos": {a: v for a, v in ref.get("algos", {}).items()
                                      if a in {arm.name for arm in c.arm_list()}}}
    c.out.mkdir(parents=True, exist_ok=True)
    (c.out / "summary.json").write_text(json.dumps(out, indent=2))
    plot_training_curves(curves, c.out / "training.png", title=f"{scenario_label(c.scenario)}, {len(c.seeds)} seeds")
    _plot_eval(out, c.out / "eval_success.png")
    if any(any(v) for v in val_curves.values()):
        plot_eval_curves(val_curves, c.out / "validation.png",
                         title=f"greedy on {scenario_label(c.scenario)} validation seeds")
    (c.out / "summary.md").write_text(to_markdown(out, c))
    return out


def _noise_evals(c: CompareConfig, arm: str) -> dict:
    """{std: per-scenario mean ± std over seeds, plus "mean": the mean over the scenarios of one seed,
    mean ± std over seeds (paper Table 1)} for every control noise all seeds were evaluated with."""
    per_seed = []
    for seed in c.seeds:
        files = {}
        for f in sorted((c.runs_root / f"{arm}__{seed}").glob("eval_noise*.json")):
            d = json.loads(f.read_text())
            files[f"{d['control_noise']:g}"] = d["scenarios"]
        per_seed.append(files)
    out = {}
    for std in sorted(set.intersection(*(set(f) for f in per_seed)) if per_seed else ()):
        evs = [f[std] for f in per_seed]
        names = list(evs[0])
        if any(list(ev) != names for ev in evs):
            continue  # seeds evaluated on different scenario lists: no common table
        keys = ("success_rate", "collision_rate", "mean_distance_m")
        row = {n: {k: _mean_std([ev[n][k] for ev in evs]) for k in keys} for n in names}
        row["mean"] = {k: _mean_std([np.mean([ev[n][k] for n in names]) for ev in evs]) for k in keys}
        out[std] = row
    return out


def _plot_eval(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos = list(summary["algos"])
    scens = list(summary["algos"][algos[0]]["eval"])
    fig, ax = plt.subplots(figsize=(1.4 * len(scens) + 2, 3.2))
    w = 0.8 / len(algos)
    for i, a in enumerate(algos):
        m = [summary["algos"][a]["eval"][s]["success_rate"][0] for s in scens]
        sd = [summary["algos"][a]["eval"][s]["success_rate"][1] for s in scens]
        ax.bar(np.arange(len(scens)) + i * w, m, w, yerr=sd, label=a, capsize=3)
    ax.set_xticks(np.arange(len(scens)) + 0.4 - w / 2, [scenario_label(s) for s in scens])
    ax.set_ylabel("greedy success rate")
    ax.set_ylim(0, 1.05)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def to_markdown(s: dict, c: CompareConfig) -> str:
    f = lambda ms, pct=False: (f"{100 * ms[0]:.1f} ± {100 * ms[1]:.1f}%" if pct  # noqa: E731
                               else f"{ms[0]:.2f} ± {ms[1]:.2f}")
    first = next(iter(s["algos"]))
    lines = [f"# {scenario_label(c.scenario)}: {' vs '.join(s['algos'])}, seeds {', '.join(map(str, c.seeds))}, "
             f"{c.episodes} episodes", "",
             "Commands: see commands.txt. Mean ± std over seeds.", "",
             "## Training (all episodes)", "",
             "| algo | reward (no shaping) | surviving distance (m) | success | collision | step interv. "
             "| episode interv. |",
             "|---|---|---|---|---|---|---|"]
    for a, r in s["algos"].items():
        t = r["train"]
        lines.append(f"| {a} | {f(t['reward'])} | {f(t['distance_m'])} | {f(t['success_rate'], True)} | "
                     f"{f(t['collision_rate'], True)} | {f(t['step_intervention_rate'], True)} | "
                     f"{f(t['episode_intervention_rate'], True)} |")
    lines += ["", f"## Greedy policy alone, {c.eval_episodes} episodes per scenario", "",
              "| algo | " + " | ".join(f"{scenario_label(k)} success" for k in s["algos"][first]["eval"]) + " |",
              "|---|" + "---|" * len(s["algos"][first]["eval"])]
    for a, r in s["algos"].items():
        lines.append(f"| {a} | " + " | ".join(f(v["success_rate"], True) for v in r["eval"].values()) + " |")
    if any("eval_best" in r for r in s["algos"].values()):
        lines += ["", "Greedy success of checkpoints/best.pt (the periodic evaluation's best on "
                  f"{scenario_label(c.scenario)} (the training scenario) validation seeds 20000+, not the test "
                  "seeds above):", "",
                  "| algo | " + " | ".join(f"{scenario_label(k)} success" for k in s["algos"][first]["eval"]) + " |",
                  "|---|" + "---|" * len(s["algos"][first]["eval"])]
        for a, r in s["algos"].items():
            if "eval_best" in r:
                lines.append(f"| {a} | " + " | ".join(f(v["success_rate"], True) for v in r["eval_best"].values())
                             + " |")
    for std in sorted({k for r in s["algos"].values() for k in r.get("eval_noise", {})}):
        names = next(r["eval_noise"][std] for r in s["algos"].values() if std in r.get("eval_noise", {}))
        names = [n for n in names if n != "mean"]
        lines += ["", f"## Greedy policy alone with control noise {std} (paper §6.3), {c.eval_episodes} episodes "
                  "per scenario", "",
                  "Mean over the scenarios: per seed, then mean ± std over seeds.", "",
                  "| algo | mean success | mean surviving distance (m) | " +
                  " | ".join(f"{scenario_label(n)} success" for n in names) + " |",
                  "|---|---|---|" + "---|" * len(names)]
        for a, r in s["algos"].items():
            if std in r.get("eval_noise", {}):
                e = r["eval_noise"][std]
                lines.append(f"| {a} | {f(e['mean']['success_rate'], True)} | {f(e['mean']['mean_distance_m'])} | "
                             + " | ".join(f(e[n]["success_rate"], True) for n in names) + " |")
    ref = s.get("reference")
    if ref and ref["algos"]:
        names = list(next(iter(s["algos"].values()))["eval"])
        lines += ["", f"## Beside the reference ({ref['summary']}, seeds "
                  f"{', '.join(map(str, ref['config'].get('seeds', [])))})", "",
                  "| algo | run | " + " | ".join(f"{scenario_label(n)} success" for n in names)
                  + " | training collisions | human-driven steps |", "|---|---|" + "---|" * (len(names) + 2)]
        for a in s["algos"]:
            for label, r in (("this", s["algos"][a]), ("reference", ref["algos"].get(a))):
                if r is None:
                    continue
                lines.append(f"| {a} | {label} | " + " | ".join(
                    f(r["eval"][n]["success_rate"], True) if n in r["eval"] else "—" for n in names)
                    + f" | {f(r['train']['collision_rate'], True)} | {f(r['train']['step_intervention_rate'], True)} |")
    lines += ["", "![training](training.png)", "", "![eval](eval_success.png)", ""]
    if (c.out / "validation.png").exists():
        lines += ["![validation](validation.png)", ""]
    return "\n".join(lines)


def run_batch(c: CompareConfig) -> None:
    """Train every (arm, seed) not yet marked TRAINED, then evaluate what has no evaluation yet."""
    arms = c.arm_list()
    c.out.mkdir(parents=True, exist_ok=True)
    c.runs_root.mkdir(parents=True, exist_ok=True)
    # Seed-major: a batch cut off part-way has every arm at its first seeds rather than some arms at all.
    jobs = [(a, sd) for sd in c.seeds for a in arms]
    trains = [_train_cmd(c, a, sd, fresh=True) for a, sd in jobs]
    (c.out / "commands.txt").write_text("\n".join(shlex.join(x) for x in trains) + "\n")
    logs = c.runs_root / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    left = [(a, sd) for a, sd in jobs if not _done_mark(c, a.name, sd).exists()]
    if len(left) < len(jobs):
        print(f"{len(jobs) - len(left)} of {len(jobs)} trainings already done in {c.runs_root}: not run again")
    for a, sd in left:
        _set_aside_if_cut_before_checkpoint(c, f"{a.name}__{sd}")
    todo = [(_train_cmd(c, a, sd), _done_mark(c, a.name, sd)) for a, sd in left]
    _run_all([t for t, _ in todo], c.parallel, logs, "train", [d for _, d in todo],
             [f"{a.name}__{sd}" for a, sd in left])
    # The final policy of every run, and checkpoints/best.pt where periodic evaluation made one.
    evals = [_eval_cmd(c, a.name, s, ck) for a in arms for s in c.seeds for ck in ("last.pt", "best.pt")
             if ck == "last.pt" or (c.runs_root / f"{a.name}__{s}" / "checkpoints" / ck).exists()]
    if c.control_noise > 0:
        evals += [_eval_cmd(c, a.name, s, noise=c.control_noise) for a in arms for s in c.seeds]
    with open(c.out / "commands.txt", "a") as fh:
        fh.write("\n".join(shlex.join(x) for x in evals) + "\n")
    evals = [e for e in evals if not _eval_out(e).exists()]
    _run_all(evals, c.parallel, logs, "eval", names=[f"{_eval_out(e).parent.name}-{_eval_out(e).stem}" for e in evals])


def main(argv: list[str] | None = None) -> None:
    import tyro

    c = tyro.cli(CompareConfig, args=argv, description=__doc__)  # a wrong value exits 2 with the message
    c.out.mkdir(parents=True, exist_ok=True)
    c.runs_root.mkdir(parents=True, exist_ok=True)
    run_batch(c)
    print(to_markdown(summarise(c), c))


if __name__ == "__main__":
    main()
