"""``python -m hiril.up``: the whole distributed stack on one machine, as local processes.

    python -m hiril.up --workers 2 --operators 2 --episodes 400 [--consoles 1 --algo hiril --scenario 0]

Opens an embedded Zenoh router (this process, router mode, listening on ``--listen``),
then starts ``hiril.learner``, ``hiril.gate``, ``--workers`` x ``hiril.sim`` and
``--operators`` x ``hiril.operator`` and ``--consoles`` x ``hiril.console`` (web pages for
people on 127.0.0.1, ports ``--console-port`` + k) as child processes connected to it, waits
for each READY line, runs until ``--episodes`` training episodes have finished (or for
``--seconds``, or until SIGTERM / Ctrl-C), stops the children (SIGTERM, newest first) and
prints the run's summary (hiril.metrics.summarize over ``<run-dir>/episodes.jsonl``, the
learner's update count and update-to-data ratio, the wall-clock; also ``up_summary.json``).

It trains what ``hiril.train`` trains: the method's options are the same library dataclasses
with the same defaults (``--tau-risk``, ``--bc-weight``, ... as in ``hiril.train --help``), and
the run directory has hiril.train's layout, so ``hiril.evaluate --run <run-dir>`` works on it.
Children's output goes to ``<run-dir>/logs/``.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import tyro
import zenoh

from hiril.agents.base import DeviceError, require_compiler, require_device
from hiril.agents.options import AgentOptions, Algo, LearnConfig
from hiril.env.training_view import ViewConfig
from hiril.gate.intervention import InterventionConfig, settle_lookahead
from hiril.learner.service import LearnerConfig
from hiril.metrics import EpisodeMetrics, summarize
from hiril.router import RouterArgs, check_link
from hiril.sim.worker import SimConfig
from hiril.train.config import TrainConfig, check_demos
from hiril.train.rundir import RunDir, jsonable
from hiril.transport.keys import Keys
from hiril.transport.service import check_spin_us, cli_flags, parse_cli, setup_logging, stop_on_signals
from hiril.transport.session import MODES, check_endpoint, check_exposure, router_config
from hiril.up.procs import ServiceProcess, start

log = logging.getLogger("hiril.up")

OperatorModel = Literal["expert", "erroneous", "novice"]


@dataclass(frozen=True)
class UpConfig:
    """The whole stack as local processes: the same method, with the same defaults, as hiril.train."""

    workers: int = 2
    """Simulator workers (hiril.sim processes)."""
    operators: int = 2
    """Simulated operator stations (hiril.operator processes), each of --model."""
    consoles: int = 0
    """Operator consoles for people (hiril.console processes on 127.0.0.1; console k on --console-port + k)."""
    console_port: int = 8080
    """Port of the first console's page."""
    algo: Algo = "hiril"
    """Agent: hiril, td3, iarl or hula."""
    scenario: str = "0"
    """Scenario of every worker (0-5, or a spec path)."""
    seed: int = 0
    """Agent seed; worker i uses seed + i for its resets (worker 0 sees hiril.train's episodes of
    this seed), operator j seed + j."""
    model: tuple[OperatorModel, ...] = ("expert",)
    """Operator model per station: one name for all (expert, erroneous, novice), or one per
    station, cycled (--model novice expert: station 0 novice, 1 expert, 2 novice ...)."""
    episodes: int | None = None
    """Stop after this many finished training episodes, all workers together (the learner writes
    its final checkpoint, best.pt and plots; then the stack stops). None: run for --seconds or
    until SIGTERM / Ctrl-C."""
    intervention: Annotated[InterventionConfig, tyro.conf.OmitArgPrefixes] = field(
        default_factory=InterventionConfig)
    """Who drives (the gate's; hiril.gate.intervention.InterventionConfig, as hiril.train nests it)."""
    agent: Annotated[AgentOptions, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentOptions)
    """Agent options (the gate's and the learner's; hiril.agents.options)."""
    learn: Annotated[LearnConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=LearnConfig)
    """The learner's first update and update-to-data ratio (hiril.train's)."""
    utd_slack: float | None = LearnerConfig.utd_slack
    """The learner's rate limiter: the policy's steps wait while the updates are behind by more
    than this many transitions (None = off; hiril.learner --utd-slack)."""
    view: Annotated[ViewConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ViewConfig)
    """The workers' training view (hiril.train's --sensor-range, --obs-noise)."""
    eval_every: int = TrainConfig.eval_every
    """The learner's periodic greedy evaluation every this many finished episodes (hiril.train's;
    eval.jsonl, best.pt); 0 = off."""
    eval_episodes: int = TrainConfig.eval_episodes
    """Greedy episodes per periodic evaluation."""
    tensorboard: bool = TrainConfig.tensorboard
    """The learner's TensorBoard event files in <run-dir>/tb/ (hiril.train's; --no-tensorboard: none)."""
    demos: str | None = TrainConfig.demos
    """The learner's --demos: a Minari dataset whose human steps pre-fill the replay's human part (hiril.train's)."""
    demos_path: Path | None = TrainConfig.demos_path
    """Where --demos is looked up (hiril.train's)."""
    time_limit_s: float | None = None
    """Override the scenario's episode time limit (s)."""
    seconds: float | None = None
    """Run this long, then stop (None: until --episodes, SIGTERM or Ctrl-C)."""
    listen: str = "tcp/127.0.0.1:7447"
    """The embedded router's endpoint (children connect to it). One other machines can reach needs TLS and
    credentials (a tls/ endpoint with $HIRIL_ZENOH_CONFIG) or --insecure."""
    insecure: bool = False
    """Allow --listen on an address other machines can reach with no TLS and credentials (anyone who
    reaches it can join the run as a station and drive a car)."""
    connect: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = RouterArgs.connect
    """The embedded router also links to this other router, PROTO/HOST:PORT (hiril.router's --connect;
    repeat it for several): what connects to that router (e.g. another site's consoles and stations, with
    --zenoh naming it) joins this stack's run (docs/capacity.md). Another machine needs TLS or --insecure."""
    zenoh_mode: str = "peer"
    """Children's session mode: peer (they also link to each other on loopback, so the step loop
    skips the router) or client (everything through the router)."""
    run: str = "default"
    """Run name (key prefix hiril/<run>/v1)."""
    run_dir: Path = Path("runs/up")
    """The run directory (hiril.train's layout, written by the learner; logs of every process
    under <run-dir>/logs)."""
    inference: Literal["gate", "local"] = SimConfig.inference
    """Where a_RL and DU are computed (the workers' --inference): "gate" (batched at the gate, a round
    trip every step) or "local" (each worker, with the learner's weights; only steps that may need a
    human go to the gate). docs/distributed.md has the measurements behind the default."""
    spin_us: float = 0.0
    """The gate's and workers' --spin-us: poll instead of sleeping for this long while an answer is
    due (faster steps, a busy core while waiting; for machines with a core per process). 0 = sleep."""
    start_timeout_s: float = 120.0
    """Wait at most this long for each child's READY line (s)."""
    log_level: str = "INFO"

    def __post_init__(self) -> None:
        check_exposure(check_endpoint(self.listen), self.insecure)
        for e in self.connect:
            check_link(e, self.insecure, (self.listen,))
        if self.zenoh_mode not in MODES:
            raise ValueError(f"--zenoh-mode must be one of {', '.join(MODES)}, got {self.zenoh_mode!r}")
        Keys(self.run)
        if self.workers < 1 or self.operators < 0:
            raise ValueError(f"--workers must be >= 1 and --operators >= 0, got {self.workers}, {self.operators}")
        if self.consoles < 0 or not 0 < self.console_port <= 65535 - self.consoles:
            raise ValueError(f"--consoles must be >= 0 and --console-port + consoles a port, got {self.consoles}, "
                             f"{self.console_port}")
        if self.seconds is not None and self.seconds <= 0:
            raise ValueError(f"--seconds must be > 0, got {self.seconds}")
        if self.episodes is not None and self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        check_spin_us(self.spin_us)
        object.__setattr__(self, "model", (self.model,) if isinstance(self.model, str) else tuple(self.model))
        bad = [m for m in self.model if m not in ("expert", "erroneous", "novice")]
        if bad or not self.model:
            raise ValueError(f"--model must name expert, erroneous or novice (one, or one per station), got {bad}")
        self.agent.agent_config(self.algo, self.seed)  # refuses an option the algorithm does not have
        check_demos(self.demos, self.algo)
        settle_lookahead(self, self.algo, scenario=self.scenario)  # its workers: kinematic obs

    def station_model(self, j: int) -> str:
        """The operator model of station j."""
        return self.model[j % len(self.model)]

    def train_config(self) -> TrainConfig:
        """This run as hiril.train would describe it (config.json: hiril.evaluate and
        hiril.experiments.compare read a distributed run as they read an embedded one)."""
        return TrainConfig(algo=self.algo, scenario=self.scenario, seed=self.seed, episodes=self.episodes or 1,
                           operator=self.model[0] if self.operators else "none",  # type: ignore[arg-type]
                           intervention=self.intervention, agent=self.agent, view=self.view, learn=self.learn,
                           time_limit_s=self.time_limit_s, run_dir=self.run_dir, eval_every=self.eval_every,
                           eval_episodes=self.eval_episodes, tensorboard=self.tensorboard, demos=self.demos,
                           demos_path=self.demos_path)


def child_args(cfg: UpConfig) -> list[tuple[str, list[str]]]:
    """(module, argv) of every child, in start order. Each gets the method's options that differ
    from the library defaults, which every child shares."""
    common = ["--zenoh", cfg.listen, "--zenoh-mode", cfg.zenoh_mode, "--run", cfg.run, "--log-level", cfg.log_level]
    limit = ["--time-limit-s", str(cfg.time_limit_s)] if cfg.time_limit_s is not None else []
    spin = ["--spin-us", str(cfg.spin_us)] if cfg.spin_us else []
    agent = ["--algo", cfg.algo, "--seed", str(cfg.seed), *cli_flags(cfg.agent)]
    learner = ["--run-dir", str(cfg.run_dir), "--scenario", cfg.scenario, *cli_flags(cfg.learn),
               *cli_flags(cfg, ("utd_slack", "episodes", "eval_every", "eval_episodes", "tensorboard", "demos",
                                "demos_path"))]
    out = [("hiril.learner", common + agent + learner),
           ("hiril.gate", common + agent + cli_flags(cfg.intervention) + ["--hold-dir", str(cfg.run_dir / "gate")]
            + spin)]
    out += [("hiril.sim", common + ["--worker-id", f"sim-{i}", "--scenario", cfg.scenario, "--seed", str(cfg.seed + i)]
             + cli_flags(cfg.view) + cli_flags(cfg, ("inference",)) + ["--spool-dir", str(cfg.run_dir / "sims")]
             + limit + spin) for i in range(cfg.workers)]
    out += [("hiril.operator", common + ["--station-id", f"op-{j}", "--model", cfg.station_model(j),
                                         "--seed", str(cfg.seed + j)]) for j in range(cfg.operators)]
    out += [("hiril.console", common + ["--console-id", f"con-{k}", "--host", "127.0.0.1",
                                        "--port", str(cfg.console_port + k)]) for k in range(cfg.consoles)]
    return out


def episode_summary(run_dir: Path) -> dict[str, float]:
    path = run_dir / "episodes.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []
    names = EpisodeMetrics.__dataclass_fields__
    return summarize(EpisodeMetrics(**{k: v for k, v in r.items() if k in names}) for r in rows).to_dict()


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(UpConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    log.info("%s", cfg.lookahead_note)
    try:  # the learner's --device, before the router and the children start (the learner would exit 2)
        require_device(cfg.learn.device)
        if cfg.learn.compile:
            require_compiler(cfg.learn.device)
    except DeviceError as e:
        print(f"hiril.up: {e}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    logs = cfg.run_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    try:
        router = zenoh.open(router_config(cfg.listen, list(cfg.connect)))
    except zenoh.ZError as exc:
        log.error("cannot listen on %s: %s (port in use? pass --listen tcp/127.0.0.1:PORT)", cfg.listen, exc)
        return 2
    rundir = RunDir(cfg.run_dir)
    if not (cfg.run_dir / "config.json").exists():  # a restarted stack goes on with the run's own
        rundir.create({**jsonable(cfg.train_config()), "runtime": "distributed", "up": jsonable(cfg)}, exist_ok=True)
    children: list[ServiceProcess] = []
    t0, finished = time.monotonic(), False
    try:
        print(f"hiril.up READY router {cfg.listen}", flush=True)
        for module, args in child_args(cfg):
            name = args[args.index("--worker-id") + 1] if "--worker-id" in args else (
                args[args.index("--station-id") + 1] if "--station-id" in args else (
                    args[args.index("--console-id") + 1] if "--console-id" in args else module.split(".")[1]))
            children.append(start(module, args, cfg.start_timeout_s, logs / f"{name}.log"))
            log.info("%s started (pid %d)", name, children[-1].pid)
            if module == "hiril.console":
                ready = next(x for x in children[-1].lines if " READY " in x)
                log.info("%s: operators open %s", name, ready.split()[-1])
        log.info("stack up: %d workers, %d operators; run directory %s", cfg.workers, cfg.operators, cfg.run_dir)
        t0 = time.monotonic()
        deadline = None if cfg.seconds is None else t0 + cfg.seconds
        learner = children[0]
        with _EpisodeBar(cfg) as bar:
            while not stop.wait(0.5):
                bar.refresh()
                if deadline is not None and time.monotonic() >= deadline:
                    break
                if cfg.episodes is not None and learner.proc.poll() == 0:
                    finished = True  # the learner reached --episodes and wrote its final files
                    break
                dead = [c for c in children if c.proc.poll() is not None]
                if dead:
                    log.error("%s exited with %s; stopping the stack", dead[0].module, dead[0].proc.returncode)
                    return 1
        return 0
    finally:
        wall_s = time.monotonic() - t0
        for c in reversed(children):
            rc = c.stop()
            if rc != 0:
                log.warning("%s exited with %d", c.module, rc)
        router.close()
        if (cfg.run_dir / "episodes.jsonl").exists():
            summary = {**episode_summary(cfg.run_dir), **learner_summary(cfg.run_dir), "wall_s": wall_s,
                       "finished": finished}
            (cfg.run_dir / "up_summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
            print("hiril.up summary " + json.dumps(summary, sort_keys=True), flush=True)


def learner_summary(run_dir: Path) -> dict[str, float]:
    """The learner's last published figures (train_stats.jsonl): updates, measured update-to-data
    ratio, transitions by who drove, time the rate limiter held the workers."""
    rows = list(RunDir(run_dir).read("train_stats.jsonl"))
    last = rows[-1] if rows else {}
    keys = ("train/updates", "learner/received", "learner/utd", "learner/limited_s", "replay/human")
    out = {k: float(last[k]) for k in keys if k in last}
    for src in ("rl", "human", "fallback"):
        out[f"steps/{src}"] = float(sum(v for k, v in last.items() if k.startswith("learner/from/")
                                        and k.endswith("/" + src)))
    return out


class _EpisodeBar:
    """A progress bar of the learner's finished episodes (episodes.jsonl), with rolling rates."""

    def __init__(self, cfg: UpConfig) -> None:
        from tqdm.auto import tqdm

        self.path = cfg.run_dir / "episodes.jsonl"
        self.bar = tqdm(total=cfg.episodes, unit="ep", dynamic_ncols=True, disable=cfg.episodes is None)
        self.rows: list[dict] = []
        self._pos = 0

    def __enter__(self) -> _EpisodeBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.close()

    def refresh(self) -> None:
        if self.bar.disable or not self.path.exists():
            return
        with open(self.path, encoding="utf-8") as fh:
            fh.seek(self._pos)
            text = fh.read()
        done = text[: text.rfind("\n") + 1]
        self._pos += len(done.encode("utf-8"))
        new = [json.loads(x) for x in done.splitlines() if x.strip()]
        if new:
            self.rows += new
            last = self.rows[-50:]
            self.bar.update(len(new))
            human = sum(r.get("human_steps", 0) for r in last) / max(1, sum(r.get("steps", 0) for r in last))
            self.bar.set_postfix(coll=f"{sum(bool(r.get('collision')) for r in last) / len(last):.2f}",
                                 human=f"{human:.2f}")


if __name__ == "__main__":
    sys.exit(main())
