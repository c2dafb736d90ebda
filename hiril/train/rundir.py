"""A training run's directory: resolved config, per-episode metrics, stats, checkpoints, plots.

Layout (``runs/{scenario}__{algo}__{seed}__{time}/``)::

    config.json          resolved configuration (every field, defaults included)
    episodes.jsonl       one EpisodeMetrics per line, appended as episodes finish
    train_stats.jsonl    one update-stats record per logging interval
    eval.jsonl           one periodic greedy evaluation per line
    transitions.log      every transition with its labels (hiril.transport.translog; hiril.learner's, and
                         hiril.train's unless --no-transitions): what hiril.experiments.export reads
    starts.jsonl         one line per start or resume of the run: code version, machine, command
                         (RunDir.record_start), so a result says what code made it
    tb/                  TensorBoard event files of the same records (hiril.train.tensorboard;
                         --no-tensorboard: none)
    checkpoints/         ckpt_{episode:05d}.pt, last.pt, best.pt
    plots/*.png          training curves
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import enum
import errno
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hiril.train.tensorboard import TensorBoardLog


def jsonable(obj: Any) -> Any:
    """``obj`` (dataclasses, enums, paths, numpy scalars ...) as plain JSON values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and obj != obj:  # NaN
        return None
    if hasattr(obj, "item") and callable(obj.item):  # numpy / torch scalars
        return obj.item()
    return obj


def run_name(scenario: str, algo: str, seed: int, now: float | None = None) -> str:
    """CleanRL-style run name ``{scenario}__{algo}__{seed}__{unix time}``."""
    return f"{scenario}__{algo}__{seed}__{int(now if now is not None else time.time())}"


def code_version() -> str:
    """The git commit of the hiril package's checkout (``+dirty`` with uncommitted changes to tracked
    files), or the installed package version where it is not a checkout (a wheel install: site-packages
    has no ``.git``, and a git repository further up, one the venv happens to sit in, is not hiril's)."""
    root = Path(__file__).resolve().parents[2]
    if (root / ".git").exists():
        try:
            rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                 timeout=10)
            if rev.returncode == 0:
                dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                       capture_output=True, text=True, timeout=10).stdout.strip()
                return rev.stdout.strip() + ("+dirty" if dirty else "")
        except (OSError, subprocess.SubprocessError):
            pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"hiril {version('hiril')}"
    except PackageNotFoundError:
        return "unknown"


def machine() -> str:
    """One line: architecture, CPUs, Python and torch."""
    import torch

    return (f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
            f"torch {torch.__version__}")


def save_checkpoint(state: Any, path: Path) -> Path:
    """``torch.save(state, path)`` so that a kill at any moment leaves either the previous file or the
    new one, never a torn one: written to ``path.tmp``, then renamed over ``path``. A failed write (a
    full disk) removes the temporary file and raises OSError naming ``path``; the previous file stays."""
    import torch

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        torch.save(state, tmp)
    except (OSError, RuntimeError) as exc:  # torch reports a failed write as RuntimeError
        tmp.unlink(missing_ok=True)
        raise OSError(getattr(exc, "errno", None) or errno.EIO,
                      f"cannot write the checkpoint {path} ({exc}); the previous {path.name}, if any, is untouched. "
                      "Free space (or fix the directory) and save again") from exc
    tmp.replace(path)
    return path


class RunDir:
    """Writes (and reads back) the files of one run."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.checkpoints = self.path / "checkpoints"
        self.plots = self.path / "plots"
        self.tb: TensorBoardLog | None = None  # open_tensorboard(): records with a step go there too

    def create(self, config: Any, exist_ok: bool = False) -> RunDir:
        if self.path.exists() and any(self.path.iterdir()) and not exist_ok:
            raise FileExistsError(
                f"run directory {self.path} already exists and is not empty; "
                "pass a new --run-dir, or --resume to continue that run"
            )
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        self.plots.mkdir(parents=True, exist_ok=True)
        (self.path / "config.json").write_text(json.dumps(jsonable(config), indent=2, sort_keys=True))
        return self

    def record_start(self, role: str, **state: Any) -> dict[str, Any]:
        """Append this process's start to starts.jsonl: when, which code (:func:`code_version`), which
        machine, the command line, and ``state`` (e.g. the episode a resume starts from)."""
        row = {"time": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"), "role": role,
               "code": code_version(), "machine": machine(), "argv": sys.argv, **state}
        self.append("starts.jsonl", row)
        return row

    def starts(self) -> list[dict[str, Any]]:
        """The run's starts (:meth:`record_start`), oldest first; [] for a run made before they were recorded."""
        return list(self.read("starts.jsonl"))

    def open_tensorboard(self, purge_step: int | None = None) -> TensorBoardLog:
        """Write TensorBoard event files into ``tb/`` from now on (appending to those already there;
        ``purge_step``: hide their events from this env step on, for a run resumed from a checkpoint)."""
        from hiril.train.tensorboard import TB_DIR, TensorBoardLog

        if self.tb is None:
            self.tb = TensorBoardLog(self.path / TB_DIR, purge_step=purge_step)
        return self.tb

    def append(self, name: str, record: Any, step: int | None = None) -> None:
        """One JSON line of ``record`` to ``name``; with ``step`` (env steps) and open_tensorboard()
        also its scalars to the event files (hiril.train.tensorboard.SCALARS), flushed."""
        row = jsonable(record)
        with open(self.path / name, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(row, sort_keys=True) + "\n")
        if step is not None and self.tb is not None:
            self.tb.write(name, row, step)

    def close(self) -> None:
        """Close the event files (the JSONL files are closed after each append)."""
        if self.tb is not None:
            self.tb.close()
            self.tb = None

    def read(self, name: str) -> Iterator[dict[str, Any]]:
        p = self.path / name
        if not p.exists():
            return iter(())
        return (json.loads(line) for line in p.read_text().splitlines() if line.strip())

    def episodes(self) -> list[dict[str, Any]]:
        """episodes.jsonl, one row per (worker, episode) in episode order: where a run killed after its
        last checkpoint logged episodes that its resume ran again, the later row counts (files written
        before :meth:`cut_back` existed hold both)."""
        return self._last_by("episodes.jsonl", lambda r: (int(r["episode"]), str(r.get("worker", ""))))

    def evals(self) -> list[dict[str, Any]]:
        """eval.jsonl, one row per evaluation (its ``episode``) in order, the later row counting as in
        :meth:`episodes`."""
        return self._last_by("eval.jsonl", lambda r: (int(r["episode"]),))

    def _last_by(self, name: str, key: Callable[[dict[str, Any]], tuple]) -> list[dict[str, Any]]:
        rows = {key(r): r for r in self.read(name)}
        return [rows[k] for k in sorted(rows)]

    def cut_back(self, episode: int) -> dict[str, int]:
        """Drop what a killed run logged after the checkpoint a resume starts from (``episode`` episodes
        done): episodes.jsonl rows numbered >= ``episode``, eval.jsonl and train_stats.jsonl rows taken after
        it (their ``episode`` > ``episode``; the evaluation at a checkpoint's episode precedes it). Each file
        is rewritten whole and replaced atomically. Returns the rows dropped per file."""
        keep = {"episodes.jsonl": lambda r: int(r["episode"]) < episode,
                "eval.jsonl": lambda r: int(r.get("episode", -1)) <= episode,
                "train_stats.jsonl": lambda r: int(r.get("episode", -1)) <= episode}
        dropped: dict[str, int] = {}
        for name, ok in keep.items():
            p = self.path / name
            if not p.exists():
                continue
            lines = [ln for ln in p.read_text(encoding="utf-8").splitlines() if ln.strip()]
            kept = [ln for ln in lines if ok(json.loads(ln))]
            if len(kept) == len(lines):
                continue
            tmp = p.with_name(p.name + ".tmp")
            tmp.write_text("".join(ln + "\n" for ln in kept), encoding="utf-8")
            tmp.replace(p)
            dropped[name] = len(lines) - len(kept)
        return dropped

    def config(self) -> dict[str, Any]:
        p = self.path / "config.json"
        if not p.exists():
            raise FileNotFoundError(f"{p} not found: is {self.path} a run directory made by hiril.train?")
        return json.loads(p.read_text())
