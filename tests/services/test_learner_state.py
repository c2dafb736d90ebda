"""The learner's durable state: replay rebuilt from checkpoint + log after a crash."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from hiril.learner.state import LearnerState, to_replay
from hiril.replay.buffer import ReplayConfig
from hiril.train.loop import TrainConfig
from hiril.transport.codec import encode
from hiril.transport.messages import EpisodeAbort, Transition, obs_to_bytes

OBS = 5


@pytest.fixture(autouse=True)
def _threads() -> None:
    torch.set_num_threads(1)


def tr(worker: str, episode: int, step: int, source: str = "rl", done: bool = False) -> Transition:
    o, shape = obs_to_bytes(np.full(OBS, step, np.float32))
    o2, _ = obs_to_bytes(np.full(OBS, step + 1, np.float32))
    human = source == "human"
    return Transition(sender="gate-0", worker=worker, episode=episode, step=step, obs=o, next_obs=o2, obs_shape=shape,
                      action=[0.3, 0.3] if source != "rl" else [0.1, 0.1], action_rl=[0.1, 0.1],
                      action_h=None if source == "rl" else [0.3, 0.3], reward=1.0,
                      reward_shaped=0.0 if human and step == 1 else 1.0, terminated=done, truncated=False,
                      du_rl=0.2, du_h=0.1 if source != "rl" else None, delta=int(human), source=source,  # type: ignore[arg-type]
                      station="op-0" if human else "", weight_version=1, info={"distance_travelled": float(step)})


def make(path: Path, tensorboard: bool = False) -> LearnerState:
    return LearnerState(path, "hiril", TrainConfig(algo="hiril").agent_config(), ReplayConfig(capacity=256),
                        tensorboard=tensorboard)


def feed(state: LearnerState, msgs: list) -> None:
    for m in msgs:
        state.log.append(encode(m))  # durable first, as the learner does
        state.abort(m) if isinstance(m, EpisodeAbort) else state.add(m)


def test_fallback_and_rl_rows_have_no_human_action() -> None:
    fb, hu = to_replay(tr("w", 0, 0, "fallback")), to_replay(tr("w", 0, 1, "human"))
    assert not fb.delta and np.all(fb.a_h == 0) and fb.du_h == 0.0 and list(fb.action) == pytest.approx([0.3, 0.3])
    assert hu.delta and list(hu.a_h) == pytest.approx([0.3, 0.3]) and hu.du_h == pytest.approx(0.1)
    assert hu.reward == 0.0  # the shaped reward goes to replay


def test_restart_rebuilds_replay_and_open_episodes_from_checkpoint_and_log(tmp_path: Path) -> None:
    run = tmp_path / "run"
    s = make(run)
    feed(s, [tr("a", 0, 0), tr("a", 0, 1, "human"), tr("b", 0, 0), tr("a", 0, 2, "human")])
    s.save()  # checkpoint mid-episode
    feed(s, [tr("a", 0, 3, done=True), tr("b", 0, 1, "fallback"),
             EpisodeAbort(sender="gate-0", worker="b", episode=0, steps=2)])
    rows_before = (run / "episodes.jsonl").read_text().splitlines()
    s.log.close()  # crash: no checkpoint after the last three records
    r = make(run)
    assert r.received == 6 and len(r.replay) == 6 and r.replay.n_human == 2
    assert sorted(r.replay.get(np.arange(6)).obs[:, 0].tolist()) == [0, 0, 1, 1, 2, 3]
    rows = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == len(rows_before) == 2  # not written twice
    a = next(x for x in rows if x["worker"] == "a")
    assert (a["steps"], a["human_steps"], a["takeovers"], a["distance_m"]) == (4, 2, 1, 3.0)
    b = next(x for x in rows if x["worker"] == "b")
    assert b["steps"] == 2 and b["extra"] == {"truncated": True, "end": "worker_lost"}
    feed(r, [tr("a", 1, 0)])  # goes on
    assert r.received == 7
    r.close()


def test_checkpoint_holds_agent_and_replay(tmp_path: Path) -> None:
    s = make(tmp_path / "run")
    feed(s, [tr("a", 0, i) for i in range(3)])
    s.agent.n_updates = 42
    s.weight_version = 5
    s.save()
    s.close()
    r = make(tmp_path / "run")
    assert (r.agent.n_updates, r.weight_version, len(r.replay)) == (42, 5, 3)
    r.close()


def test_logged_transitions_are_known_as_duplicates_across_a_restart(tmp_path: Path) -> None:
    """A gate re-sends its last seconds after a learner restart; what is logged already is a duplicate."""
    run = tmp_path / "run"
    s = make(run)
    feed(s, [tr("a", 0, 0), tr("a", 0, 1)])
    s.save()
    ab = EpisodeAbort(sender="gate-0", worker="b", episode=3, steps=1)
    feed(s, [tr("a", 0, 2), tr("b", 3, 0), ab])  # after the checkpoint: only in the log
    s.close()
    s2 = make(run)  # restart: checkpoint + log
    try:
        for m in (tr("a", 0, 0), tr("a", 0, 2), tr("b", 3, 0), ab):
            assert s2.is_duplicate(m), m
        for m in (tr("a", 0, 3), tr("a", 1, 0), tr("b", 4, 0), tr("c", 0, 0)):
            assert not s2.is_duplicate(m), m
    finally:
        s2.close()


def test_an_episode_cut_off_by_a_lost_gate_ends_truncated_when_the_next_one_starts(tmp_path: Path) -> None:
    """A gate killed mid-episode sends no EpisodeAbort; its successor starts the worker at the
    next episode number. The learner then ends the open episode as truncated ("gate_lost")
    instead of leaving it open for ever, and a late row of it counts as a duplicate."""
    run = tmp_path / "run"
    s = make(run)
    feed(s, [tr("a", 3, 0), tr("a", 3, 1, "human"), tr("a", 3, 2), tr("b", 0, 0)])
    assert not (run / "episodes.jsonl").exists() or not (run / "episodes.jsonl").read_text().strip()
    feed(s, [tr("a", 4, 0)])  # the new gate's first row for worker a
    rows = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["worker"] == "a" and rows[0]["episode"] == 3
    assert rows[0]["steps"] == 3 and rows[0]["human_steps"] == 1
    assert rows[0]["extra"] == {"truncated": True, "end": "gate_lost"}
    assert s.is_duplicate(tr("a", 3, 5)) and not s.is_duplicate(tr("b", 0, 1))  # b's episode is untouched
    assert s.cut_episodes == 1 and s.episodes_done == 1
    s.close()
    r = make(run)  # rebuilt from the log: the cut is not written twice
    assert len((run / "episodes.jsonl").read_text().splitlines()) == 1 and r.cut_episodes == 1
    r.close()


def test_episode_scalars_go_to_the_event_files_at_the_received_count_once_across_a_restart(tmp_path: Path) -> None:
    """The learner's rollout/ and human/ scalars (hiril.train.tensorboard): one event per episodes.jsonl
    row, at the transitions received when it ended (env steps, as hiril.train's), none written twice
    when the log is re-read after a crash."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    s = make(run, tensorboard=True)
    feed(s, [tr("a", 0, 0), tr("b", 0, 0), tr("a", 0, 1, "human", done=True)])  # a's episode ends at 3 received
    s.save()
    feed(s, [tr("b", 0, 1, done=True)])  # after the checkpoint: only in the log (and episodes.jsonl)
    s.log.close()  # crash
    r = make(run, tensorboard=True)
    feed(r, [tr("a", 1, 0, done=True)])
    r.close()
    rows = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    reward = acc.Scalars("rollout/reward")
    assert [e.step for e in reward] == [3, 4, 5] and len(rows) == 3
    assert [e.value for e in acc.Scalars("human/takeovers")] == [r["takeovers"] for r in rows] == [1, 0, 0]
    assert [e.value for e in acc.Scalars("rollout/distance_m")] == pytest.approx([r["distance_m"] for r in rows])


def test_episode_extra_counts_the_lookahead_steps_across_a_restart_as_hiril_train_writes_them(tmp_path: Path) -> None:
    """A distributed episode's row carries what an embedded one does (hiril.train.loop): the steps the
    look-ahead alone gave to the operator (``lookahead_steps``, kept in the checkpoint of an open
    episode), whether a human drove the last step and its DU; without the look-ahead no count."""
    import msgspec

    run = tmp_path / "run"
    s = make(run)
    flags = [False, True, True, False]
    ahead = [msgspec.structs.replace(tr("a", 0, k, "human" if f else "rl", done=k == 3), lookahead=f)
             for k, f in enumerate(flags)]
    feed(s, ahead[:2] + [tr("b", 0, 0), tr("b", 0, 1, "human", done=True)])
    s.save()  # a's episode is open, one look-ahead step counted
    feed(s, ahead[2:3])
    s.log.close()  # crash: the third step is in the log only
    r = make(run)
    feed(r, ahead[3:])
    rows = {x["worker"]: x for x in map(json.loads, (run / "episodes.jsonl").read_text().splitlines())}
    assert rows["a"]["extra"] == {"du_rl_last": 0.2, "human_at_end": False, "lookahead_steps": 2}
    assert rows["b"]["extra"] == {"du_rl_last": 0.2, "human_at_end": True}  # the look-ahead off: no count
    r.close()


def test_an_open_episode_from_a_checkpoint_older_than_the_lookahead_count_goes_on_counting(tmp_path: Path) -> None:
    """A checkpoint written before EpisodeRecorder had ``lookahead_steps`` restores its open episodes
    with the field at its initial value, so a flagged step after the restart is counted, not a crash."""
    import msgspec

    run = tmp_path / "run"
    s = make(run)
    feed(s, [tr("a", 0, 0)])
    path = s.save()
    s.log.close()
    state = torch.load(path, weights_only=False)
    for d in state["recorders"].values():
        d.pop("lookahead_steps")  # as an older learner wrote it
    torch.save(state, path)
    r = make(run)
    feed(r, [msgspec.structs.replace(tr("a", 0, 1, "human", done=True), lookahead=True)])
    row = json.loads((run / "episodes.jsonl").read_text().splitlines()[-1])
    assert row["steps"] == 2 and row["extra"]["lookahead_steps"] == 1
    r.close()
