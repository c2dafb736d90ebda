"""Nothing lost: the sim workers' ledgers against the learner's transition log.

    python -m hiril.experiments.ledger RUN_DIR --ledgers sim-0.ledger sim-1.ledger [--faults faults.jsonl]

Every env step a worker recorded in its ledger (``hiril.sim --ledger``, hiril.sim.ledger) is put
in one class against ``RUN_DIR/transitions.log`` and ``RUN_DIR/episodes.jsonl``:

- delivered: in the log exactly once.

- duplicated: in the log more than once.

- truncated:R: not in the log; one of the last steps of an episode the learner ended truncated
  with reason R: ``worker_lost`` (the gate's EpisodeAbort: the worker vanished; the step in flight
  has no s_{t+1}) or ``gate_lost`` (the worker's next episode came first: its gate died with them).

- unsent:H: not in the log; an episode none of whose steps reached the learner, left by the worker
  with H = ``killed`` (it died: the gate had nothing of it to abort) or ``reset`` (a new gate met it
  mid-episode: the old one died with them).

- in_flight_end: not in the log; the last steps of a worker that reached the learner nothing later,
  taken after the learner's end less ``--end-margin-s``: the run ended (or the learner stopped) with
  them on their way. The learner's end is the latest of its log's last record, its last
  train_stats.jsonl row and (with ``--faults``) its last stop or death.

- lost: any other step not in the log: a gap inside an episode, a tail no truncation explains, an
  explained tail longer than ``--max-in-flight`` steps, or (with ``--faults``) an explanation no
  fault accounts for.

A Transition in the log that no ledger produced (its worker has one) counts as ``not_in_ledger``.
A worker killed before its gate sent anything of an episode restarts at the same episode number,
so one (worker, episode, step) can be produced twice: a logged Transition belongs to the latest
production of its key made before the gate finished it (ledger time < the Transition's ``t_ns``,
one machine's clock). An episode produced again after steps of an earlier production of it were
logged is named (``episodes_reused``): the learner takes the new steps for re-sent ones and drops
them, so they are lost.

``--faults``: JSON lines ``{"t": unix s, "service": NAME, "kind": K}`` of what happened to the
services (bench/chaos.py writes them; the final stops too): K ``kill``, ``term``, ``stop`` (the
end of the run) or ``exit`` (died by itself) is a death, ``pause`` (SIGSTOP/SIGCONT) is not.
With it, an explained step needs a death that explains it, between ``--fault-window-s`` before
the first missing step and the worker's next ledger record: ``worker_lost`` the worker or the
router, ``gate_lost`` the gate, ``unsent:killed`` the worker, ``unsent:reset`` the gate or the
router; otherwise the step is lost. Without it the learner's reasons are taken as they are.

Prints one line per class and a final JSON line; exits 1 on any lost, duplicated or
not_in_ledger step, 2 when an input cannot be read.
"""

from __future__ import annotations

import bisect
import json
import math
import sys
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import tyro

from hiril.sim.ledger import LedgerError, read_ledger

DEATHS = ("kill", "term", "stop", "exit")
EXPLAINED_BY = {"truncated:worker_lost": ("worker", "router"), "truncated:gate_lost": ("gate",),
                "unsent:killed": ("worker",), "unsent:reset": ("gate", "router")}
"""Which services' deaths explain each class ("worker": the step's own worker)."""


@dataclass(frozen=True)
class LedgerCheckConfig:
    """Compare sim ledgers with a learner run (see the module docstring)."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    """The learner's run directory (transitions.log, episodes.jsonl)."""
    ledgers: tuple[Path, ...] = ()
    """The workers' ledger files (hiril.sim --ledger), one or more."""
    faults: Path | None = None
    """JSON lines of the services' faults (bench/chaos.py's faults.jsonl): explanations must match one."""
    max_in_flight: int = 3
    """Most steps of one episode that a lost worker or gate may take with it (the step in flight,
    the transition just finished); a longer missing tail is lost."""
    end_margin_s: float = 2.0
    """A worker's last steps count as in flight at the end when taken after the learner's end less
    this (s)."""
    fault_window_s: float = 10.0
    """A death explains missing steps taken up to this long before it (s; zenoh's 10 s lease)."""
    examples: int = 20
    """How many lost / duplicated steps to name."""

    def __post_init__(self) -> None:
        if not self.ledgers:
            raise ValueError("--ledgers needs at least one ledger file (hiril.sim --ledger PATH)")
        if self.max_in_flight < 1 or self.end_margin_s < 0 or self.fault_window_s < 0:
            raise ValueError("--max-in-flight must be >= 1, --end-margin-s and --fault-window-s >= 0")


@dataclass
class Episode:
    """One episode as one worker process produced it."""

    worker: str
    episode: int
    steps: dict[int, float] = field(default_factory=dict)  # step -> ledger time (s)
    end: str = "open"  # terminated | truncated | reset | stopped | killed | open (the ledger stops in it)
    t_next: float = math.inf  # the worker's next ledger record after this episode (inf: none)
    delivered: dict[int, int] = field(default_factory=dict)  # step -> copies in the log


@dataclass
class Report:
    """Counts per class (see the module docstring) and named examples."""

    counts: Counter = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)
    episodes: Counter = field(default_factory=Counter)  # produced episodes by how the worker left them
    workers: list[str] = field(default_factory=list)
    copies: int = 0  # extra copies of duplicated steps
    longest_tail: int = 0  # longest explained missing tail of one episode (steps)
    reused: int = 0  # episodes produced again after steps of an earlier production were logged
    faults_checked: bool = False

    @property
    def produced(self) -> int:
        return sum(n for k, n in self.counts.items() if k != "not_in_ledger")

    @property
    def failed(self) -> bool:
        return self.counts["lost"] + self.counts["duplicated"] + self.counts["not_in_ledger"] > 0

    def to_dict(self) -> dict[str, Any]:
        c = self.counts
        return {"produced": self.produced, "delivered": c["delivered"], "duplicated": c["duplicated"],
                "lost": c["lost"], "not_in_ledger": c["not_in_ledger"], "in_flight_end": c["in_flight_end"],
                "explained": {k: n for k, n in sorted(c.items()) if k.startswith(("truncated:", "unsent:"))},
                "copies": self.copies, "longest_explained_tail": self.longest_tail, "episodes_reused": self.reused,
                "episodes": dict(sorted(self.episodes.items())), "workers": self.workers,
                "faults_checked": self.faults_checked, "ok": not self.failed}


def episodes_of(records: list[dict[str, Any]]) -> list[Episode]:
    """One worker's records (file order) as the episodes it produced (those with >= 1 step)."""
    out: list[Episode] = []
    cur: Episode | None = None

    def leave(how: str, t: float) -> None:
        nonlocal cur
        if cur is not None:
            if cur.end == "open":
                cur.end = how
            cur.t_next = t
        cur = None

    for r in records:
        k, t = r["k"], float(r.get("t", 0.0))
        if k == "open":
            leave("killed", t)  # the previous process left no end record: it died
        elif k == "reset":
            leave("reset", t)
            cur = Episode(r["w"], int(r["e"]))
            out.append(cur)
        elif k == "step":
            if cur is None or cur.episode != int(r["e"]) or cur.end != "open":  # no reset record: start one
                leave("reset", t)
                cur = Episode(r["w"], int(r["e"]))
                out.append(cur)
            cur.steps[int(r["s"])] = t
            if r.get("end") in ("terminated", "truncated"):
                cur.end = r["end"]
        elif k == "end" and cur is not None and cur.episode == int(r["e"]):
            cur.end = r.get("end", "reset")
    return [e for e in out if e.steps]


def check(ledger_records: list[dict[str, Any]], log_msgs: list[Any], rows: list[dict[str, Any]],
          faults: list[dict[str, Any]] | None = None, max_in_flight: int = 3, end_margin_s: float = 2.0,
          fault_window_s: float = 10.0, n_examples: int = 20, learner_end: float = 0.0) -> Report:
    """Classify every produced step (module docstring). ``log_msgs``: the decoded transitions.log
    (Transition and EpisodeAbort, delivery order); ``rows``: episodes.jsonl; ``learner_end``: the
    learner's last sign of life besides its log (unix s: its last train_stats.jsonl row)."""
    from hiril.transport.messages import EpisodeAbort, Transition

    rep = Report(faults_checked=faults is not None)
    by_worker: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in ledger_records:
        by_worker[r["w"]].append(r)
    rep.workers = sorted(by_worker)
    eps: list[Episode] = [e for w in rep.workers for e in episodes_of(by_worker[w])]
    for e in eps:
        rep.episodes[e.end] += 1
    made: dict[tuple[str, int, int], list[tuple[float, Episode]]] = defaultdict(list)
    for e in eps:
        for s, t in e.steps.items():
            made[e.worker, e.episode, s].append((t, e))
    for v in made.values():
        v.sort(key=lambda x: x[0])

    def example(text: str) -> None:
        if len(rep.examples) < n_examples:
            rep.examples.append(text)

    # The learner's side: each logged Transition to the production it belongs to; truncations.
    truncated: dict[tuple[str, int], set[str]] = defaultdict(set)
    t_end = learner_end
    for m in log_msgs:
        t_end = max(t_end, m.t_ns / 1e9)
        if isinstance(m, EpisodeAbort):
            truncated[m.worker, m.episode].add(m.reason)
        elif isinstance(m, Transition) and m.worker in by_worker:
            cands = made.get((m.worker, m.episode, m.step))
            if not cands:
                rep.counts["not_in_ledger"] += 1
                example(f"{m.worker} episode {m.episode} step {m.step}: in the log, in no ledger")
                continue
            i = bisect.bisect_right([t for t, _ in cands], m.t_ns / 1e9) - 1
            owner = cands[max(i, 0)][1]
            owner.delivered[m.step] = owner.delivered.get(m.step, 0) + 1
    for r in rows:
        extra = r.get("extra") or {}
        if extra.get("truncated") and "end" in extra:
            truncated[r.get("worker", ""), int(r["episode"])].add(str(extra["end"]))

    deaths: dict[str, list[float]] = defaultdict(list)
    for f in faults or []:
        if f.get("kind") in DEATHS:
            deaths[str(f["service"])].append(float(f["t"]))
    t_end = max([t_end, *deaths.get("learner", [])])

    made_by: dict[tuple[str, int], list[Episode]] = defaultdict(list)
    for e in eps:
        made_by[e.worker, e.episode].append(e)
    for (w, n), runs in made_by.items():
        if any(r.delivered for r in runs[:-1]):
            rep.reused += 1
            got = sum(len(r.delivered) for r in runs[:-1])
            example(f"{w} episode {n} produced {len(runs)} times, again after {got} steps of it were logged: "
                    "the learner takes the new steps for re-sent ones (a gate and the worker restarted together?)")

    def accounted(cls: str, e: Episode, t_first: float) -> bool:
        if faults is None:
            return True
        services = EXPLAINED_BY.get(cls, ("worker", "gate", "router"))
        names = [e.worker if s == "worker" else s for s in services]
        return any(t_first - fault_window_s <= t <= e.t_next for n in names for t in deaths.get(n, []))

    # The last delivered step of each worker, in production time: nothing after it reached the learner.
    last_got: dict[str, float] = defaultdict(lambda: -math.inf)
    for e in eps:
        for s in e.delivered:
            last_got[e.worker] = max(last_got[e.worker], e.steps[s])

    for e in eps:
        got = sorted(e.delivered)
        top = got[-1] if got else -1
        for s in sorted(e.steps):
            n = e.delivered.get(s, 0)
            if n == 1:
                rep.counts["delivered"] += 1
            elif n > 1:
                rep.counts["duplicated"] += 1
                rep.copies += n - 1
                example(f"{e.worker} episode {e.episode} step {s}: logged {n} times")
        tail = [s for s in sorted(e.steps) if s > top and s not in e.delivered]
        holes = [s for s in sorted(e.steps) if s < top and s not in e.delivered]
        for s in holes:
            rep.counts["lost"] += 1
            example(f"{e.worker} episode {e.episode} step {s}: missing, later steps of the episode were delivered")
        if not tail:
            continue
        t_first = e.steps[tail[0]]
        reasons = sorted(truncated.get((e.worker, e.episode), set())) if got else []
        cls = f"truncated:{reasons[0]}" if reasons else (
            f"unsent:{e.end}" if not got and e.end in ("killed", "reset") else "")
        why = ""
        if cls and len(tail) > max_in_flight:
            why = f"{cls}, but {len(tail)} steps missing (> --max-in-flight {max_in_flight})"
        elif cls and not accounted(cls, e, t_first):
            why = f"{cls}, but no fault of {'/'.join(EXPLAINED_BY.get(cls, ('any',)))} accounts for it"
        if cls and not why:
            rep.counts[cls] += len(tail)
            rep.longest_tail = max(rep.longest_tail, len(tail))
            continue
        if not why and t_first > last_got[e.worker] and t_first >= t_end - end_margin_s:
            rep.counts["in_flight_end"] += len(tail)
            continue
        rep.counts["lost"] += len(tail)
        example(f"{e.worker} episode {e.episode} steps {tail[0]}-{tail[-1]} ({len(tail)}): missing at the end of "
                f"the episode (left {e.end}); {why or 'no truncation explains it'}")
    return rep


def load(cfg: LedgerCheckConfig) -> Report:
    """Read the files of ``cfg`` and :func:`check` them."""
    from hiril.transport.codec import Decoder, Rejected
    from hiril.transport.messages import TransitionMessage
    from hiril.transport.translog import LOG_NAME, read_records

    records = [r for p in cfg.ledgers for r in read_ledger(p)]
    dec = Decoder(TransitionMessage)
    msgs = []
    for _, payload in read_records(cfg.run_dir / LOG_NAME):
        m = dec.decode(payload)
        if not isinstance(m, Rejected):
            msgs.append(m)
    ep_path = cfg.run_dir / "episodes.jsonl"
    rows = [json.loads(x) for x in ep_path.read_text().splitlines() if x.strip()] if ep_path.exists() else []
    faults = None
    if cfg.faults is not None:
        faults = [json.loads(x) for x in cfg.faults.read_text().splitlines() if x.strip()]
    stats = cfg.run_dir / "train_stats.jsonl"
    lines = [x for x in stats.read_text().splitlines() if x.strip()] if stats.exists() else []
    learner_end = float(json.loads(lines[-1]).get("t", 0.0)) if lines else 0.0
    return check(records, msgs, rows, faults, cfg.max_in_flight, cfg.end_margin_s, cfg.fault_window_s,
                 cfg.examples, learner_end)


def main(argv: list[str] | None = None) -> int:
    try:
        cfg = tyro.cli(LedgerCheckConfig, args=argv, description=__doc__)
        rep = load(cfg)
    except (OSError, ValueError, LedgerError) as e:
        print(f"hiril.experiments.ledger: {e}", file=sys.stderr)
        return 2
    d = rep.to_dict()
    print(f"{len(cfg.ledgers)} ledgers ({', '.join(rep.workers)}) against {cfg.run_dir / 'transitions.log'}: "
          f"{d['produced']} steps produced in {sum(rep.episodes.values())} episodes "
          f"({', '.join(f'{k} {n}' for k, n in sorted(rep.episodes.items()))})")
    names = ["delivered", "duplicated", *d["explained"], "in_flight_end", "lost", "not_in_ledger"]
    width = max(len(k) for k in names) + 2
    for k in names:
        print(f"  {k:<{width}}{rep.counts[k]:>8}")
    if not rep.faults_checked:
        print("  (no --faults: the learner's truncation reasons are taken as they are)")
    for x in rep.examples:
        print(f"  ! {x}")
    print(json.dumps(d, sort_keys=True))
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
