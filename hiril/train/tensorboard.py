"""TensorBoard event files of a run, beside its JSONL: ``RUN_DIR/tb/`` (``tensorboard --logdir runs``).

hiril.train and hiril.learner write them through :meth:`hiril.train.rundir.RunDir.append`: each
JSONL record that has a global step becomes the scalars below, so the event files and the JSONL
hold the same values (float32 in the event files). The scalars, by file:

* episodes.jsonl, per finished episode: ``rollout/`` (reward, reward_shaped, steps, distance_m,
  success, collision, off_road, timeout) and ``human/`` (steps, step_rate, takeovers, intervened,
  shaping, fallback_steps); :func:`hiril.metrics.episode_scalars`;
* train_stats.jsonl, per stats flush: every namespaced value of the record, i.e. ``train/`` (the
  agent's :class:`~hiril.agents.protocol.UpdateStats`), ``risk/``, ``replay/`` and
  ``time/env_steps`` (and the learner's ``learner/``, ``weights/``, ``transport/``);
* eval.jsonl, per periodic greedy evaluation: ``eval/`` (success_rate, collision_rate,
  off_road_rate, mean_distance_m, mean_reward).

The global step of every scalar is the env-step count: hiril.train's ``total_steps`` and
hiril.learner's received transitions (all workers together), this episode's last step included.
Both runtimes count the same thing with it, so an embedded and a distributed run of one
configuration line up on one axis; the episode number does not (the learner's episodes finish
out of order across workers, and episodes differ in length), nor does the update count (it
follows the update-to-data ratio, and is 0 before learning_starts). The threshold's budget
(30k steps) is in env steps too.

A resumed hiril.train run writes a new event file into the same ``tb/`` with ``purge_step`` =
the checkpoint's step + 1, so events an interrupted run wrote after its last checkpoint are hidden
by TensorBoard rather than drawn twice.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from hiril.metrics import episode_scalars

OPT_OUT = "--no-tensorboard"
TB_DIR = "tb"
"""The event files' folder inside a run directory."""


class TensorBoardError(RuntimeError):
    """The event files cannot be written (no tensorboard package, a bad directory); names the way out."""


def stats_scalars(record: Mapping[str, Any]) -> dict[str, float]:
    """Every namespaced numeric value of a train_stats.jsonl record (``train/...``, ``risk/...``,
    ``replay/...``); un-namespaced keys (``episode``, ``t``) and None (a NaN) are left out."""
    return {k: float(v) for k, v in record.items() if "/" in k and _number(v)}


def eval_scalars(row: Mapping[str, Any]) -> dict[str, float]:
    """``eval/<name>`` of an eval.jsonl row; its position (episode, env_steps) and size (episodes) are left out."""
    return {f"eval/{k}": float(v) for k, v in row.items() if k not in ("episode", "env_steps", "episodes")
            and _number(v)}


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v))


#: The scalars of a record, by the JSONL file it is appended to.
SCALARS: dict[str, Callable[[Mapping[str, Any]], dict[str, float]]] = {
    "episodes.jsonl": episode_scalars, "train_stats.jsonl": stats_scalars, "eval.jsonl": eval_scalars}


def require_tensorboard() -> type:
    """``torch.utils.tensorboard.SummaryWriter``, or a :class:`TensorBoardError` saying how to do without it."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as e:
        raise TensorBoardError(f"TensorBoard event files need the tensorboard package ({e}): "
                               f"pip install 'tensorboard>=2.14', or pass {OPT_OUT} to write only the JSONL") from e
    return SummaryWriter


class TensorBoardLog:
    """One run's event files in ``logdir`` (RUN_DIR/tb/): :meth:`write` a JSONL record's scalars at a
    global step (env steps), flushed at once; :meth:`close` at the end of the run."""

    def __init__(self, logdir: str | Path, purge_step: int | None = None) -> None:
        writer_cls = require_tensorboard()
        self.logdir = Path(logdir)
        if self.logdir.exists() and not self.logdir.is_dir():
            raise TensorBoardError(f"{self.logdir} is a file, not a directory for TensorBoard event files: "
                                   f"move it away, or pass {OPT_OUT}")
        try:
            self.writer = writer_cls(log_dir=str(self.logdir), purge_step=purge_step)
        except OSError as e:
            raise TensorBoardError(f"cannot write TensorBoard event files to {self.logdir} ({e}); "
                                   f"pass {OPT_OUT} to write only the JSONL") from e

    def write(self, name: str, record: Mapping[str, Any], step: int) -> dict[str, float]:
        """The scalars of ``record`` (a row of the JSONL file ``name``) at global step ``step`` (env
        steps); returns them. A file without scalars (none in :data:`SCALARS`) writes nothing."""
        if not isinstance(step, int) or isinstance(step, bool) or step < 0:
            raise ValueError(f"the TensorBoard step is an env-step count >= 0, got {step!r} for {name}")
        make = SCALARS.get(name)
        scalars = make(record) if make is not None else {}
        for tag, value in scalars.items():
            self.writer.add_scalar(tag, value, global_step=step)
        if scalars:
            self.writer.flush()
        return scalars

    def close(self) -> None:
        self.writer.close()
