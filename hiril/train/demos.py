"""Human-in-the-loop data as Minari datasets: the fields, the datasets directory, and ``--demos``.

``python -m hiril.experiments.export RUN --out ID`` writes a run's transitions as a Minari
dataset; ``python -m hiril.train --demos ID`` (and hiril.learner, hiril.up) reads one back and
pre-fills the human part of the replay (D2, Delta = 1) with its human-driven steps before the
first step, so that the takeovers of earlier runs are learned from again.

Per Minari episode of N steps: ``observations`` [N + 1, *obs_shape] (s_0 .. s_N), ``actions``
[N, A] the executed action (Eq. 22), ``rewards`` [N] the env reward r_t (without the Eq. (25)
shaping), ``terminations`` / ``truncations`` [N]. ``infos`` holds :data:`FIELDS`, N + 1 rows each
as Minari's own infos: row t < N is step t (taken from observations[t]), row N (beside the final
observation, no step) is padding: NaN, -1, False, "".

minari is an optional dependency (``pip install 'hiril[minari]'``), imported only here, when used.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hiril.replay.buffer import ReplayBuffer, Transition

log = logging.getLogger(__name__)

FIELDS = {
    "a_rl": "[A] a_RL, the actor's proposal with its exploration noise (Eq. 21)",
    "a_h": "[A] a_H, the operator's action; NaN where no human drove (Delta = 0)",
    "du_rl": "DU(s_t, a_RL) (Eq. 16-20; hula: the return variance; td3, iarl: 0)",
    "du_h": "DU(s_t, a_H) (Eq. 28); NaN where no human drove",
    "delta": "Delta_t: True where the human (operator) drove, the D2 rows (Eq. 24)",
    "source": "who drove: rl, human or fallback (distributed: no station answered in time)",
    "station": "the station that drove (distributed) or the simulated operator (embedded); '' on rl steps",
    "weight_version": "the policy's weights: the published version (distributed) or the update count "
                      "(embedded); -1 where unknown",
    "reward_shaped": "r_t + the Eq. (25) onset term: the reward the learner stored",
    "episode": "the training episode (of its worker) the step belongs to",
    "step": "the step's index t within that training episode",
    "worker": "the sim worker (distributed); '' for the embedded runtime",
}
"""The per-step fields of an exported dataset's ``infos`` (each N + 1 rows, see the module docstring)."""

HUMAN_FIELDS = ("delta", "a_rl", "a_h", "du_rl", "du_h", "reward_shaped")
"""What --demos reads from ``infos`` besides observations, actions, terminations and truncations."""

OBS_OPTIONS = ("obs", "obs_gaps", "obs_slots")
"""The run options that make two observations of one shape mean the same (a dataset's metadata
``hiril.env`` records them; --demos refuses a dataset whose differ from the run's)."""


class DemosError(ValueError):
    """A dataset that --demos cannot use (missing, another observation, no human steps)."""


def require_minari(what: str) -> Any:
    """The minari module, or a one-line error that says how to install it."""
    try:
        import minari
    except ImportError:
        raise DemosError(f"{what} needs the minari package: pip install 'hiril[minari]' "
                         "(or pip install 'minari[hdf5]')") from None
    return minari


@contextlib.contextmanager
def datasets_path(path: Path | str | None) -> Iterator[Path]:
    """Within the block Minari reads and writes datasets under ``path`` (its MINARI_DATASETS_PATH,
    restored afterwards); None: as set, else ~/.minari/datasets. Yields the directory in force."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    if path is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())
    try:
        yield Path(os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets")
    finally:
        if path is not None:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old


@dataclass(frozen=True)
class Demos:
    """The human-driven steps of a dataset as replay rows (every field with a leading B axis)."""

    dataset_id: str
    rows: Transition
    episodes: int
    """Minari episodes that had at least one human step."""
    obs_shape: tuple[int, ...]
    act_dim: int
    env: dict[str, Any]
    """The recording run's observation options (metadata ``hiril.env``; {} when not an export of ours)."""

    def __len__(self) -> int:
        return int(np.asarray(self.rows.delta).shape[0])

    def check(self, obs_shape: tuple[int, ...], act_dim: int, run_env: dict[str, Any]) -> None:
        """Refuse (DemosError) a dataset whose observations or actions are not this run's."""
        what = f"--demos {self.dataset_id}"
        if tuple(obs_shape) != self.obs_shape or act_dim != self.act_dim:
            raise DemosError(f"{what}: its observations have shape {self.obs_shape} and actions {self.act_dim} values, "
                             f"this run's env {tuple(obs_shape)} and {act_dim}: export a dataset from a run with "
                             "this run's --obs, --obs-slots and scenario")
        differ = [f"--{k.replace('_', '-')} {self.env[k]!r} (this run: {run_env[k]!r})"
                  for k in OBS_OPTIONS if k in self.env and k in run_env and self.env[k] != run_env[k]]
        if differ:
            raise DemosError(f"{what}: recorded with other observation options: {', '.join(differ)}; the "
                             "observations would not mean what this run's do")


def read_demos(dataset_id: str, data_path: Path | str | None = None) -> Demos:
    """The human steps (Delta = 1) of Minari dataset ``dataset_id`` under ``data_path`` (see
    :func:`datasets_path`), in the dataset's order, as replay rows: s_t, a_t (= a_H), the stored
    shaped reward, s_{t+1}, the flags, a_RL, a_H, DU(s, a_RL), DU(s, a_H)."""
    minari = require_minari("--demos")
    with datasets_path(data_path) as where:
        try:
            ds = minari.load_dataset(dataset_id)
        except (FileNotFoundError, ValueError) as e:
            have = sorted(minari.list_local_datasets()) if where.exists() else []
            raise DemosError(f"--demos {dataset_id}: no such dataset in {where} ({e}); there: "
                             f"{', '.join(have) or 'none'} (--demos-path sets the directory)") from None
    obs_shape = tuple(int(d) for d in ds.observation_space.shape)
    act_dim = int(np.prod(ds.action_space.shape))
    parts: dict[str, list[np.ndarray]] = {k: [] for k in Transition._fields}
    episodes = 0
    for ep in ds.iterate_episodes():
        n = len(ep)
        infos = ep.infos or {}
        missing = [k for k in HUMAN_FIELDS if k not in infos]
        if missing:
            raise DemosError(f"--demos {dataset_id}: episode {ep.id} has no infos {missing}; --demos reads "
                             "datasets written by python -m hiril.experiments.export")
        idx = np.flatnonzero(np.asarray(infos["delta"][:n], dtype=bool))
        if idx.size == 0:
            continue
        episodes += 1
        obs = np.asarray(ep.observations, dtype=np.float32)
        f32 = {k: np.asarray(infos[k], np.float32)[idx] for k in ("a_rl", "a_h", "du_rl", "du_h")}
        cols = {"obs": obs[idx], "next_obs": obs[idx + 1], "action": np.asarray(ep.actions, np.float32)[idx],
                "reward": np.asarray(infos["reward_shaped"], np.float32)[idx],
                "terminated": np.asarray(ep.terminations, bool)[idx],
                "truncated": np.asarray(ep.truncations, bool)[idx], "delta": np.ones(idx.size, bool), **f32}
        for k, v in cols.items():
            if v.dtype != bool and not np.all(np.isfinite(v)):
                raise DemosError(f"--demos {dataset_id}: episode {ep.id} has NaN/inf {k} on a human step")
            parts[k].append(v)
    if not episodes:
        raise DemosError(f"--demos {dataset_id}: the dataset has no human-driven steps (infos delta all False)")
    rows = Transition(**{k: np.concatenate(v) for k, v in parts.items()})
    env = (ds.storage.metadata.get("hiril") or {}).get("env") or {}
    return Demos(dataset_id, rows, episodes, obs_shape, act_dim, dict(env))


def prefill(replay: ReplayBuffer, demos: Demos) -> int:
    """Add the demos' rows to ``replay`` (into its human ring where it has one); more rows than fit
    keep the newest. Returns the rows added."""
    cap = replay.config.human_capacity or replay.config.capacity
    rows = demos.rows if len(demos) <= cap else Transition(*(np.asarray(x)[-cap:] for x in demos.rows))
    replay.add(rows)
    return min(len(demos), cap)
