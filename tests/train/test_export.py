"""A run's transitions as a Minari dataset (hiril.experiments.export) and hiril.train --demos,
through the real CLIs on a tiny embedded run; the distributed learner's log through LearnerState."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

minari = pytest.importorskip("minari", reason="minari is not installed (pip install -e '.[dev]' has it)")

TRAIN = ["-m", "hiril.train", "--algo", "hiril", "--eval-every", "0", "--threads", "1", "--no-progress",
         "--operator", "expert", "--no-tensorboard"]


def _run(args: list[str], timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout)


def _rows(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _load(data: Path, name: str):
    from hiril.train.demos import datasets_path

    with datasets_path(data):
        return minari.load_dataset(name)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 episodes (the second cut at 80 steps), the expert driving much of it (the budget starts at 80%)."""
    path = tmp_path_factory.mktemp("export") / "run"
    out = _run([*TRAIN, "--episodes", "2", "--max-steps", "80", "--learning-starts", "32", "--checkpoint-every", "1",
                "--run-dir", str(path)])
    assert out.returncode == 0, out.stderr[-3000:]
    return path


@pytest.fixture(scope="module")
def data(run: Path) -> Path:
    """The run exported in full through the CLI, as hiril/tiny-v0."""
    data = run.parent / "datasets"
    out = _run(["-m", "hiril.experiments.export", str(run), "--out", "hiril/tiny-v0", "--data-path", str(data)])
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.splitlines()[-1])["from"] == "transitions.log"
    return data


def _check_fields(ds, episodes: list[dict]) -> int:
    """Every per-step field present and consistent; returns the human steps."""
    human = 0
    for ep, row in zip(ds.iterate_episodes(), episodes, strict=True):
        n, inf = len(ep), ep.infos
        assert n == row["steps"] and ep.observations.shape == (n + 1, 66) and ep.actions.shape == (n, 2)
        assert all(len(inf[k]) == n + 1 for k in ("a_rl", "a_h", "du_rl", "du_h", "delta", "source", "station",
                                                   "weight_version", "reward_shaped", "episode", "step", "worker"))
        delta = inf["delta"][:n]
        source = np.array([s.decode() for s in inf["source"][:n]])
        assert np.array_equal(np.isnan(inf["a_h"][:n]).any(axis=1), ~delta)  # a_H NaN exactly where no human drove
        assert np.array_equal(np.isnan(inf["du_h"][:n]), ~delta)
        assert np.array_equal(source == "human", delta) and set(source) <= {"rl", "human"}  # no fallback embedded
        assert np.array_equal(ep.actions[delta], inf["a_h"][:n][delta])
        assert np.array_equal(ep.actions[~delta], inf["a_rl"][:n][~delta])
        assert {s.decode() for s in inf["station"][:n][delta]} <= {"expert"}
        assert np.all(np.diff(inf["weight_version"][:n]) >= 0)  # the update count of the acting policy
        assert row["episode"] > 0 or inf["weight_version"][0] == 0
        assert list(inf["step"][:n]) == list(range(n)) and set(inf["episode"]) == {row["episode"]}
        assert int(delta.sum()) == row["human_steps"]
        assert ep.rewards.sum() == pytest.approx(row["reward"], abs=1e-4)  # the env reward: no shaping
        assert inf["reward_shaped"][:n].sum() == pytest.approx(row["shaped_reward"], abs=1e-3)
        assert ep.terminations[-1] or ep.truncations[-1]
        human += int(delta.sum())
    return human


def test_export_writes_one_minari_episode_per_training_episode_with_the_labels(run: Path, data: Path) -> None:
    episodes = _rows(run / "episodes.jsonl")
    ds = _load(data, "hiril/tiny-v0")
    assert ds.total_episodes == len(episodes) == 2
    assert ds.total_steps == sum(e["steps"] for e in episodes) == 80
    assert ds.observation_space.shape == (66,) and ds.action_space.shape == (2,)
    human = _check_fields(ds, episodes)
    assert human > 0
    meta = ds.storage.metadata["hiril"]
    assert meta["human_steps"] == human and meta["from"] == "transitions.log" and meta["not_recovered"] == []
    assert meta["skipped"]["cut_episodes_ending_truncated"] == 1  # the second, cut by --max-steps
    spec = json.loads(ds.storage.metadata["eval_env_spec"])  # loading needed no SUMO; the env is named
    assert spec["id"] == "hiril/Drive-S0-v0" and spec["kwargs"] == {"scenario": "s0", "obs": "kinematic"}


def test_only_human_exports_each_takeover_as_an_episode(run: Path, data: Path) -> None:
    from hiril.experiments.export import ExportConfig, export

    export(ExportConfig(run=run, out="hiril/tiny-human-v0", only="human", data_path=data))
    full, ds = _load(data, "hiril/tiny-v0"), _load(data, "hiril/tiny-human-v0")
    takeovers = sum(e["takeovers"] for e in _rows(run / "episodes.jsonl"))
    assert ds.total_episodes == takeovers
    assert ds.total_steps == full.storage.metadata["hiril"]["human_steps"]
    for ep in ds.iterate_episodes():
        n = len(ep)
        assert ep.infos["delta"][:n].all() and np.array_equal(ep.actions, ep.infos["a_h"][:n])
        assert ep.terminations[-1] or ep.truncations[-1]
        assert np.all(np.diff(ep.infos["step"][:n]) == 1)  # one contiguous stretch of its training episode


def test_a_run_without_its_log_is_exported_from_the_checkpoints_replay(run: Path, data: Path,
                                                                      tmp_path: Path) -> None:
    from hiril.experiments.export import ExportConfig, export

    old = tmp_path / "old"
    shutil.copytree(run, old)
    (old / "transitions.log").unlink()
    meta = export(ExportConfig(run=old, out="hiril/tiny-replay-v0", data_path=data))
    assert meta["from"].startswith("checkpoints/last.pt") and "weight_version (-1)" in meta["not_recovered"]
    a, b = _load(data, "hiril/tiny-v0"), _load(data, "hiril/tiny-replay-v0")
    assert b.total_episodes == a.total_episodes  # a tiny run: nothing overwritten in the replay yet
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        assert np.array_equal(ea.observations, eb.observations) and np.array_equal(ea.actions, eb.actions)
        for k in ("a_rl", "a_h", "du_rl", "du_h", "delta", "reward_shaped", "step"):
            assert np.array_equal(ea.infos[k], eb.infos[k], equal_nan=True), k
        assert eb.rewards == pytest.approx(ea.rewards, abs=1e-5)  # recomputed from the float32 shaped reward
        assert (eb.infos["weight_version"] == -1).all()


def test_a_resumed_run_logs_the_steps_after_its_checkpoint_once(run: Path, tmp_path: Path) -> None:
    """Killed after episode 0's checkpoint: the resumed run cuts transitions.log back to it and logs
    episode 1 again, the same bytes as the run that was not stopped."""
    killed = tmp_path / "killed"
    shutil.copytree(run, killed)
    shutil.copy(killed / "checkpoints" / "ckpt_00001.pt", killed / "checkpoints" / "last.pt")
    out = _run(["-m", "hiril.train", "--resume", str(killed), "--no-progress"])
    assert out.returncode == 0, out.stderr[-3000:]
    assert (killed / "transitions.log").read_bytes() == (run / "transitions.log").read_bytes()


def test_demos_prefill_the_human_part_of_the_replay_and_a_wrong_observation_is_refused(
        run: Path, data: Path, tmp_path: Path) -> None:
    ds = _load(data, "hiril/tiny-v0")
    n_demo = ds.storage.metadata["hiril"]["human_steps"]
    new = tmp_path / "new"
    out = _run([*TRAIN, "--episodes", "1", "--max-steps", "40", "--learning-starts", "1", "--seed", "3",
                "--demos", "hiril/tiny-v0", "--demos-path", str(data), "--run-dir", str(new)])
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"{n_demo} human steps of" in out.stderr
    first = _rows(new / "train_stats.jsonl")[0]
    assert first["replay/human"] == n_demo + _rows(new / "episodes.jsonl")[0]["human_steps"]
    assert json.loads((new / "config.json").read_text())["demos"] == "hiril/tiny-v0"

    bad = _run([*TRAIN, "--episodes", "1", "--max-steps", "40", "--obs-slots", "nearest", "--demos", "hiril/tiny-v0",
                "--demos-path", str(data), "--run-dir", str(tmp_path / "bad")])
    assert bad.returncode == 2 and "--obs-slots 'lanes' (this run: 'nearest')" in bad.stderr, bad.stderr[-2000:]
    assert not (tmp_path / "bad").exists()  # refused before the run directory was made


def test_demos_refuse_a_dataset_of_another_shape_and_td3(run: Path, data: Path) -> None:
    from hiril.train.config import TrainConfig
    from hiril.train.demos import DemosError, read_demos

    demos = read_demos("hiril/tiny-v0", data)
    with pytest.raises(DemosError, match=r"shape \(66,\).*this run's env \(5,\)"):
        demos.check((5,), 2, {})
    with pytest.raises(ValueError, match="--algo td3 has no option --demos"):
        TrainConfig(algo="td3", demos="hiril/tiny-v0")
    with pytest.raises(DemosError, match="no such dataset"):
        read_demos("hiril/none-v0", data)


def test_the_distributed_learners_log_exports_with_stations_fallback_and_versions(tmp_path: Path) -> None:
    """A log built through the learner's own API (LearnerState), as tests/services/test_learner_state.py
    does, exported; then a new learner pre-filled from it with --demos."""
    from hiril.experiments.export import ExportConfig, export
    from hiril.learner.state import LearnerState
    from hiril.replay.buffer import ReplayConfig
    from hiril.train.config import TrainConfig
    from hiril.train.demos import read_demos
    from hiril.transport.codec import encode
    from hiril.transport.messages import EpisodeAbort, Transition, obs_to_bytes

    def tr(worker: str, episode: int, step: int, source: str = "rl", done: bool = False) -> Transition:
        o, shape = obs_to_bytes(np.full(5, step, np.float32))
        return Transition(sender="gate-0", worker=worker, episode=episode, step=step, obs=o,
                          next_obs=obs_to_bytes(np.full(5, step + 1, np.float32))[0], obs_shape=shape,
                          action=[0.1, 0.1] if source == "rl" else [0.3, -0.3], action_rl=[0.1, 0.1],
                          action_h=None if source == "rl" else [0.3, -0.3], reward=1.0,
                          reward_shaped=0.0 if source == "human" and step == 1 else 1.0, terminated=done,
                          truncated=False, du_rl=0.2, du_h=None if source == "rl" else 0.1,
                          delta=int(source == "human"), source=source,  # type: ignore[arg-type]
                          station="op-0" if source == "human" else "", weight_version=3 + step, info={})

    def state(path: Path, **kw) -> LearnerState:
        return LearnerState(path, "hiril", TrainConfig().agent_config(), ReplayConfig(capacity=64),
                            config={"algo": "hiril", "runtime": "distributed", "obs": "kinematic", "obs_gaps": True,
                                    "obs_slots": "lanes"}, **kw)

    run = tmp_path / "dist"
    s = state(run)
    for m in [tr("sim-0", 0, 0), tr("sim-1", 0, 0), tr("sim-0", 0, 1, "human"), tr("sim-1", 0, 1, "fallback"),
              tr("sim-0", 0, 2, "human", done=True), EpisodeAbort(sender="gate-0", worker="sim-1", episode=0, steps=2),
              tr("sim-0", 1, 0)]:  # the last: an episode in flight when the learner stopped
        s.log.append(encode(m))
        s.abort(m) if isinstance(m, EpisodeAbort) else s.add(m)
    s.close()
    meta = export(ExportConfig(run=run, out="hiril/dist-v0", data_path=tmp_path / "data"))
    assert meta["episodes"] == 2 and meta["skipped"]["logged_episodes_not_in_episodes_jsonl"] == 1
    ds = _load(tmp_path / "data", "hiril/dist-v0")
    a, b = list(ds.iterate_episodes())  # episodes.jsonl's order: sim-0's finished first
    assert [w.decode() for w in a.infos["worker"][:3]] == ["sim-0"] * 3 and a.terminations[-1]
    assert [x.decode() for x in a.infos["station"][:3]] == ["", "op-0", "op-0"]
    assert list(a.infos["weight_version"]) == [3, 4, 5, -1] and list(a.rewards) == [1.0, 1.0, 1.0]
    assert list(a.infos["reward_shaped"][:3]) == [1.0, 0.0, 1.0]
    assert [x.decode() for x in b.infos["source"][:2]] == ["rl", "fallback"] and not b.infos["delta"].any()
    assert np.isnan(b.infos["a_h"]).all() and list(b.actions[1]) == pytest.approx([0.3, -0.3])
    assert b.truncations[-1] and not b.terminations[-1]  # its worker was lost

    r = state(tmp_path / "next", demos=read_demos("hiril/dist-v0", tmp_path / "data"), run_env={"obs": "kinematic"})
    r.add(tr("sim-0", 0, 0))
    assert r.replay.n_human == 2 and len(r.replay) == 3
    r.close()
