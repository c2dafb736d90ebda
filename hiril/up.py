"""``python -m hiril.up``: the whole distributed stack on one machine, as local processes.

    python -m hiril.up --workers 2 --operators 2 [--consoles 1 --algo hiril --scenario 0 --seconds 60]

Opens an embedded Zenoh router (this process, router mode, listening on ``--listen``),
then starts ``hiril.learner``, ``hiril.gate``, ``--workers`` x ``hiril.sim`` and
``--operators`` x ``hiril.operator`` and ``--consoles`` x ``hiril.console`` (web pages for
people on 127.0.0.1, ports ``--console-port`` + k) as child processes connected to it, waits
for each READY line, runs for ``--seconds`` (or until SIGTERM / Ctrl-C), stops the children
(SIGTERM, newest first) and prints the run's episode summary (hiril.metrics.summarize
over ``<run-dir>/episodes.jsonl``). Children's output goes to ``<run-dir>/logs/``.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from hiril.metrics import EpisodeMetrics, summarize
from hiril.services.common import check_spin_us, parse_cli, setup_logging, stop_on_signals
from hiril.services.procs import ServiceProcess, start
from hiril.transport.keys import Keys
from hiril.transport.session import MODES, check_endpoint, router_config

log = logging.getLogger("hiril.up")


@dataclass(frozen=True)
class UpConfig:
    """The whole stack as local processes."""

    workers: int = 2
    """Simulator workers (hiril.sim processes)."""
    operators: int = 2
    """Simulated operator stations (hiril.operator processes)."""
    consoles: int = 0
    """Operator consoles for people (hiril.console processes on 127.0.0.1; console k on --console-port + k)."""
    console_port: int = 8080
    """Port of the first console's page."""
    algo: str = "hiril"
    """Agent: hiril, td3, iarl or hula."""
    scenario: str = "0"
    """Scenario of every worker (0-5)."""
    seed: int = 0
    """Agent seed; worker i uses seed + i for its resets, operator j seed + j."""
    model: str = "expert"
    """Operator model of every station: expert, erroneous or novice."""
    tau_risk: float = 1.0
    """Takeover threshold of Eq. (23)."""
    learning_starts: int = 256
    """Transitions before the learner's first update."""
    time_limit_s: float | None = None
    """Override the scenario's episode time limit (s)."""
    seconds: float | None = None
    """Run this long, then stop (None: until SIGTERM / Ctrl-C)."""
    listen: str = "tcp/127.0.0.1:7447"
    """The embedded router's endpoint (children connect to it)."""
    zenoh_mode: str = "peer"
    """Children's session mode: peer (they also link to each other on loopback, so the step loop
    skips the router) or client (everything through the router)."""
    run: str = "default"
    """Run name (key prefix hiril/<run>/v1)."""
    run_dir: Path = Path("runs/up")
    """The learner's run directory (logs of every process under <run-dir>/logs)."""
    spin_us: float = 0.0
    """The gate's and workers' --spin-us: poll instead of sleeping for this long while an answer is
    due (faster steps, a busy core while waiting; for machines with a core per process). 0 = sleep."""
    start_timeout_s: float = 120.0
    """Wait at most this long for each child's READY line (s)."""
    log_level: str = "INFO"

    def __post_init__(self) -> None:
        check_endpoint(self.listen)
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
        check_spin_us(self.spin_us)
        if self.model not in ("expert", "erroneous", "novice"):
            raise ValueError(f"--model must be expert, erroneous or novice, got {self.model!r}")


def child_args(cfg: UpConfig) -> list[tuple[str, list[str]]]:
    """(module, argv) of every child, in start order."""
    common = ["--zenoh", cfg.listen, "--zenoh-mode", cfg.zenoh_mode, "--run", cfg.run, "--log-level", cfg.log_level]
    limit = ["--time-limit-s", str(cfg.time_limit_s)] if cfg.time_limit_s is not None else []
    spin = ["--spin-us", str(cfg.spin_us)] if cfg.spin_us else []
    out = [("hiril.learner", common + ["--algo", cfg.algo, "--seed", str(cfg.seed), "--run-dir", str(cfg.run_dir),
                                       "--learning-starts", str(cfg.learning_starts)]),
           ("hiril.gate", common + ["--algo", cfg.algo, "--seed", str(cfg.seed), "--tau-risk", str(cfg.tau_risk),
                                    "--hold-dir", str(cfg.run_dir / "gate")] + spin)]
    out += [("hiril.sim", common + ["--worker-id", f"sim-{i}", "--scenario", cfg.scenario, "--seed", str(cfg.seed + i)]
             + limit + spin) for i in range(cfg.workers)]
    out += [("hiril.operator", common + ["--station-id", f"op-{j}", "--model", cfg.model, "--seed", str(cfg.seed + j)])
            for j in range(cfg.operators)]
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
    stop = stop_on_signals()
    logs = cfg.run_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    try:
        router = zenoh.open(router_config(cfg.listen))
    except zenoh.ZError as exc:
        log.error("cannot listen on %s: %s (port in use? pass --listen tcp/127.0.0.1:PORT)", cfg.listen, exc)
        return 2
    children: list[ServiceProcess] = []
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
        deadline = None if cfg.seconds is None else time.monotonic() + cfg.seconds
        while not stop.wait(0.5):
            if deadline is not None and time.monotonic() >= deadline:
                break
            dead = [c for c in children if c.proc.poll() is not None]
            if dead:
                log.error("%s exited with %s; stopping the stack", dead[0].module, dead[0].proc.returncode)
                return 1
        return 0
    finally:
        for c in reversed(children):
            rc = c.stop()
            if rc != 0:
                log.warning("%s exited with %d", c.module, rc)
        router.close()
        if (cfg.run_dir / "episodes.jsonl").exists():
            print("hiril.up summary " + json.dumps(episode_summary(cfg.run_dir), sort_keys=True), flush=True)


if __name__ == "__main__":
    sys.exit(main())
