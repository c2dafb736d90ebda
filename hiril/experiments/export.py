"""A run's transitions as a Minari dataset, labels included.

    python -m hiril.experiments.export runs/<run> --out hiril/s0-expert-v0 [--only human] [--data-path DIR]
    python -c "import minari; d = minari.load_dataset('hiril/s0-expert-v0'); print(d[0].infos['delta'])"

One Minari episode per training episode, in episodes.jsonl's order (a distributed run's: the
order they finished in), with the per-step fields of hiril.train.demos.FIELDS in ``infos``.
``--only human``: one Minari episode per takeover, each maximal run of human-driven steps of a
training episode; it ends truncated where control went back to the policy.

Where the steps come from:

* ``transitions.log`` of the run directory: every step of a distributed run (hiril.learner) or
  of an embedded one (hiril.train, unless --no-transitions), with every label;
* else the replay of ``checkpoints/last.pt`` (embedded runs made before the log, or with
  --no-transitions): only the last ``replay.capacity`` steps (38,400: about the last 100 of a
  400-episode run; the oldest, partly overwritten episode is left out), the raw reward recomputed
  from the shaped one (float32) by the Eq. (25) onset rule, no weight versions (-1). A run whose
  replay kept human rows in a ring of their own (--replay.human-capacity) has lost the order of
  its steps and is refused.

The observations are what the agent saw while training (its --sensor-range and --obs-noise view).
The dataset needs no SUMO to load: the spaces are written out, and where the run's env is a
registered id with its default options (``hiril/Drive-S0-v0`` ...) it is recorded as the eval env
(``dataset.recover_environment(eval_env=True)``). The metadata key ``hiril`` says which run, what
was exported, the field meanings and what could not be recovered.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tyro

from hiril.train.demos import FIELDS, DemosError, datasets_path, require_minari
from hiril.train.rundir import RunDir, code_version
from hiril.transport.translog import LOG_NAME

ID_RE = re.compile(r"([-\w]+/)*[-\w]+-v\d+")
ARRAYS = ("action", "reward", "reward_shaped", "terminated", "truncated", "a_rl", "a_h", "du_rl", "du_h", "delta",
          "source", "station", "weight_version", "step")
"""The per-step columns of an :class:`Episode` (each [N, ...]); ``obs`` is [N + 1, ...]."""


@dataclass(frozen=True)
class ExportConfig:
    """Write a run's transitions as a Minari dataset (see the module docstring)."""

    run: Annotated[Path, tyro.conf.Positional]
    """The run directory (hiril.train's or hiril.up's / hiril.learner's)."""
    out: str
    """The dataset id, Minari's form [namespace/]name-vN, e.g. hiril/s0-expert-v0."""
    only: Literal["all", "human"] = "all"
    """all: every training episode; human: each takeover (a maximal run of human-driven steps) as an episode."""
    data_path: Path | None = None
    """Minari datasets directory to write into. None: $MINARI_DATASETS_PATH, else ~/.minari/datasets."""
    author: str | None = None
    """The dataset's author (Minari metadata)."""

    def __post_init__(self) -> None:
        if not ID_RE.fullmatch(self.out):
            raise ValueError(f"--out {self.out!r}: a Minari dataset id is [namespace/]name-vN, e.g. hiril/s0-expert-v0")


@dataclass
class Episode:
    """One training episode's steps (or a takeover of it): ``cols`` as in :data:`ARRAYS`."""

    worker: str
    episode: int
    seed: int | None
    obs: np.ndarray  # [N + 1, *obs_shape] float32
    cols: dict[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.cols["action"].shape[0])


def episodes_from_log(path: Path) -> tuple[dict[tuple[str, int], Episode], dict[str, int]]:
    """Every (worker, episode) of a transition log with contiguous steps from 0, and counts of what was not."""
    from hiril.transport.codec import Decoder, Rejected
    from hiril.transport.messages import EpisodeAbort, TransitionMessage, obs_from_bytes
    from hiril.transport.translog import read_records

    dec = Decoder(TransitionMessage)
    msgs: dict[tuple[str, int], list[Any]] = {}
    skipped = {"rejected_records": 0, "episodes_with_missing_steps": 0}
    for _, payload in read_records(path):
        m = dec.decode(payload)
        if isinstance(m, Rejected):
            skipped["rejected_records"] += 1
        elif not isinstance(m, EpisodeAbort):
            msgs.setdefault((m.worker, m.episode), []).append(m)
    out = {}
    for key, ms in msgs.items():
        ms.sort(key=lambda m: m.step)
        if [m.step for m in ms] != list(range(len(ms))):
            skipped["episodes_with_missing_steps"] += 1
            continue
        obs = np.stack([obs_from_bytes(m.obs, m.obs_shape) for m in ms] + [obs_from_bytes(ms[-1].next_obs,
                                                                                         ms[-1].obs_shape)])
        nan2 = [float("nan")] * len(ms[0].action)
        cols = {"action": [m.action for m in ms], "reward": [m.reward for m in ms],
                "reward_shaped": [m.reward_shaped for m in ms], "terminated": [m.terminated for m in ms],
                "truncated": [m.truncated for m in ms], "a_rl": [m.action_rl for m in ms],
                "a_h": [m.action_h if m.delta and m.action_h is not None else nan2 for m in ms],
                "du_rl": [m.du_rl for m in ms],
                "du_h": [m.du_h if m.delta and m.du_h is not None else float("nan") for m in ms],
                "delta": [bool(m.delta) for m in ms], "source": [m.source for m in ms],
                "station": [m.station for m in ms], "weight_version": [m.weight_version for m in ms],
                "step": [m.step for m in ms]}
        out[key] = Episode(key[0], key[1], None, obs.astype(np.float32), _typed(cols))
    return out, skipped


def episodes_from_replay(run: Path, cfg: dict[str, Any], rows: list[dict[str, Any]]
                         ) -> tuple[dict[tuple[str, int], Episode], dict[str, int]]:
    """The complete episodes still in an embedded run's replay (checkpoints/last.pt), cut by
    episodes.jsonl's step counts from the newest back; see the module docstring."""
    import torch

    from hiril.replay.buffer import ReplayBuffer
    from hiril.train.config import config_from_json

    tc = config_from_json(cfg)
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    obs = state["replay"]["data"]["obs"]
    replay = ReplayBuffer(tuple(obs.shape[1:]), int(state["replay"]["data"]["action"].shape[1]), tc.replay)
    replay.load_state_dict(state["replay"])
    if replay.h_size > 0:
        raise ValueError(f"{run}: its replay kept human rows in a ring of their own (--replay.human-capacity), so "
                         f"the order of its steps is lost; and it has no {LOG_NAME} to export instead")
    size, pos = replay.size, replay.pos
    order = np.arange(size) if size < tc.replay.capacity else np.r_[pos:size, 0:pos]  # oldest first
    d = replay.get(order)._asdict()
    done = int(state["episode"])
    r_p = tc.intervention.r_p if tc.intervention.shaping else 0.0
    out: dict[tuple[str, int], Episode] = {}
    end = size
    for row in reversed(rows[:done]):
        n = int(row["steps"])
        if n > end:  # this one and those before it: overwritten (wholly or in part)
            break
        s = slice(end - n, end)
        delta = d["delta"][s].astype(bool)
        if int(delta.sum()) != int(row["human_steps"]):
            raise ValueError(f"{run}: the replay's steps of episode {row['episode']} do not match episodes.jsonl "
                             f"({int(delta.sum())} human steps, the log says {row['human_steps']})")
        prev = np.r_[False, delta[:-1]]
        shaped = d["reward"][s].astype(np.float64)
        human = delta[:, None]
        cols = {"action": d["action"][s], "reward": shaped - r_p * (delta & ~prev), "reward_shaped": shaped,
                "terminated": d["terminated"][s], "truncated": d["truncated"][s], "a_rl": d["a_rl"][s],
                "a_h": np.where(human, d["a_h"][s], np.nan), "du_rl": d["du_rl"][s],
                "du_h": np.where(delta, d["du_h"][s], np.nan), "delta": delta,
                "source": np.where(delta, "human", "rl").tolist(),
                "station": np.where(delta, tc.operator, "").tolist(),
                "weight_version": np.full(n, -1), "step": np.arange(n)}
        obs = np.concatenate([d["obs"][s], d["next_obs"][s][-1:]])
        key = (row.get("worker", ""), int(row["episode"]))
        out[key] = Episode(key[0], key[1], None, obs.astype(np.float32), _typed(cols))
        end -= n
    return out, {}


def _typed(cols: dict[str, Any]) -> dict[str, np.ndarray]:
    f32 = ("action", "a_rl", "a_h", "du_rl", "du_h", "reward_shaped")
    out = {k: np.asarray(v, dtype=np.float32 if k in f32 else None) for k, v in cols.items()}
    out["reward"] = out["reward"].astype(np.float64)
    for k in ("terminated", "truncated", "delta"):
        out[k] = out[k].astype(bool)
    for k in ("weight_version", "step"):
        out[k] = out[k].astype(np.int64)
    return out


def takeovers(ep: Episode) -> list[Episode]:
    """Each maximal run of human-driven steps of ``ep`` as an episode of its own (ends truncated
    where control went back to the policy)."""
    delta = ep.cols["delta"]
    edges = np.flatnonzero(np.diff(np.r_[0, delta.astype(np.int8), 0]))  # starts, ends (exclusive), interleaved
    out = []
    for a, b in zip(edges[::2], edges[1::2]):
        cols = {k: v[a:b].copy() for k, v in ep.cols.items()}
        if not (cols["terminated"][-1] or cols["truncated"][-1]):
            cols["truncated"][-1] = True
        out.append(Episode(ep.worker, ep.episode, None, ep.obs[a:b + 1], cols))
    return out


def _infos(ep: Episode) -> dict[str, Any]:
    """Minari infos: every field of FIELDS, N + 1 rows (the last one padding)."""
    pad = {np.dtype(np.float32): np.nan, np.dtype(np.int64): -1, np.dtype(bool): False}
    out: dict[str, Any] = {}
    for k in FIELDS:
        if k in ("episode", "worker"):
            continue
        v = ep.cols[k]
        if v.dtype.kind in "UO":
            out[k] = [str(x) for x in v] + [""]
        else:
            out[k] = np.concatenate([v, np.full((1, *v.shape[1:]), pad[v.dtype], v.dtype)])
    n = len(ep) + 1
    out["episode"] = np.full(n, ep.episode, np.int64)
    out["worker"] = [ep.worker] * n
    return out


def eval_env_spec(cfg: dict[str, Any]):
    """The registered gymnasium id's spec that makes this run's env, or None when its options are
    not the env's defaults (a DriveEnv EnvConfig is not JSON, so a spec cannot carry it)."""
    import gymnasium as gym

    import hiril  # noqa: F401 - registers the ids
    from hiril.env.drive_env import EnvConfig

    if cfg.get("obs_gaps", False) != EnvConfig.obs_gaps or cfg.get("obs_slots", "nearest") != EnvConfig.obs_slots:
        return None
    scenario = str(cfg.get("scenario", "0"))
    m = re.fullmatch(r"s?([0-5])", scenario)
    base = gym.spec(f"hiril/Drive-S{m[1]}-v0" if m else "hiril/Drive-v0")
    kwargs = {**base.kwargs, "obs": cfg.get("obs", "kinematic")}
    if not m:
        kwargs["scenario"] = scenario
    if cfg.get("time_limit_s") is not None:
        kwargs["time_limit_s"] = cfg["time_limit_s"]
    return dataclasses.replace(base, kwargs=kwargs)


def export(c: ExportConfig) -> dict[str, Any]:
    """Write the dataset; returns the metadata written under ``hiril``."""
    import gymnasium as gym

    from hiril.env.drive_env import OBS_BOUNDS

    minari = require_minari("hiril.experiments.export")
    from minari.data_collector import EpisodeBuffer

    rundir = RunDir(c.run)
    cfg = rundir.config()
    rows: dict[tuple[str, int], dict[str, Any]] = {}
    for r in rundir.read("episodes.jsonl"):  # a killed run's rows after its checkpoint come again: the last counts
        rows[(r.get("worker", ""), int(r["episode"]))] = r
    log_path = c.run / LOG_NAME
    if log_path.exists():
        found, skipped = episodes_from_log(log_path)
        source = LOG_NAME
        lost = []
    elif cfg.get("runtime") == "distributed":
        raise ValueError(f"{c.run}: a distributed run without {LOG_NAME}; nothing to export")
    else:
        found, skipped = episodes_from_replay(c.run, cfg, list(rows.values()))
        source = "checkpoints/last.pt (replay)"
        lost = ["the episodes before the replay's oldest complete one (skipped.training_episodes_not_found)",
                "weight_version (-1)", "rewards: recomputed from the stored shaped reward (float32) by Eq. (25)"]
    episodes, missing = [], 0
    for key, r in rows.items():
        ep = found.pop(key, None)
        if ep is None:  # replay: overwritten; log: a run resumed from a checkpoint made before the log
            missing += 1
            continue
        ep.seed = (r.get("extra") or {}).get("seed")
        if not (ep.cols["terminated"][-1] or ep.cols["truncated"][-1]):  # cut: --max-steps, a lost worker
            ep.cols["truncated"][-1] = True
            skipped["cut_episodes_ending_truncated"] = skipped.get("cut_episodes_ending_truncated", 0) + 1
        episodes.append(ep)
    skipped["training_episodes_not_found"] = missing
    skipped["logged_episodes_not_in_episodes_jsonl"] = len(found)  # in flight at the end, or beyond --episodes
    if c.only == "human":
        episodes = [t for ep in episodes for t in takeovers(ep)]
    if not episodes:
        raise ValueError(f"{c.run}: no {'human-driven ' if c.only == 'human' else ''}steps to export")
    shape, act_dim = episodes[0].obs.shape[1:], episodes[0].cols["action"].shape[1]
    obs_space = gym.spaces.Box(*OBS_BOUNDS[cfg.get("obs", "kinematic")], shape, np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
    buffers = [EpisodeBuffer(seed=ep.seed, observations=ep.obs, actions=ep.cols["action"],
                             rewards=ep.cols["reward"], terminations=ep.cols["terminated"],
                             truncations=ep.cols["truncated"], infos=_infos(ep)) for ep in episodes]
    runtime = cfg.get("runtime", "embedded")
    view = cfg.get("view") or {}
    meta = {"run": str(c.run), "runtime": runtime, "algo": cfg.get("algo"), "scenario": cfg.get("scenario"),
            "seed": cfg.get("seed"), "operator": cfg.get("operator"), "from": source, "only": c.only,
            "episodes": len(episodes), "steps": int(sum(len(e) for e in episodes)),
            "human_steps": int(sum(e.cols["delta"].sum() for e in episodes)), "training_episodes": len(rows),
            "skipped": skipped, "not_recovered": lost, "fields": FIELDS,
            "rewards": "the env reward r_t, without the Eq. (25) onset term (infos reward_shaped has it)",
            "env": {"scenario": cfg.get("scenario"), "obs": cfg.get("obs", "kinematic"),
                    "obs_gaps": cfg.get("obs_gaps", False), "obs_slots": cfg.get("obs_slots", "nearest"),
                    "time_limit_s": cfg.get("time_limit_s"), "sensor_range": view.get("sensor_range"),
                    "obs_noise": view.get("obs_noise")},
            "code": code_version(), "exported": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")}
    spec = eval_env_spec(cfg)
    with datasets_path(c.data_path), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*(is set to None|env_spec is None)", category=UserWarning)
        ds = minari.create_dataset_from_buffers(
            c.out, buffers, env=None, eval_env=spec, observation_space=obs_space, action_space=act_space,
            algorithm_name=f"{cfg.get('algo')} ({runtime}, operator {cfg.get('operator')})", author=c.author,
            code_permalink=f"hiril {code_version()}", data_format="hdf5",
            description=(f"HiRIL on SUMO: run {c.run.name}, {meta['episodes']} "
                         f"{'takeovers' if c.only == 'human' else 'training episodes'}, {meta['steps']} steps, "
                         f"{meta['human_steps']} human-driven; per-step labels in infos, see metadata 'hiril'"))
        ds.storage.update_metadata({"hiril": meta})
    return meta


def main(argv: list[str] | None = None) -> int:
    c = tyro.cli(ExportConfig, args=argv, description=__doc__)
    try:
        meta = export(c)
    except (ValueError, FileNotFoundError, DemosError) as e:
        print(f"hiril.experiments.export: {e}", file=sys.stderr)
        return 2
    print(json.dumps({k: meta[k] for k in ("episodes", "steps", "human_steps", "from", "skipped")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
