"""The gate's per-worker bookkeeping: matching replies, Eq. (25) shaping, labels."""

from __future__ import annotations

import numpy as np

from hiril.gate.book import InFlight, WorkerBook, make_transition
from hiril.gate.intervention import InterventionConfig
from hiril.transport.codec import Decoder, encode
from hiril.transport.messages import StepObs, Transition, obs_to_bytes


def obs_msg(step: int, seq: int = -1, reward: float = 0.0, episode: int = 3, terminated: bool = False) -> StepObs:
    data, shape = obs_to_bytes(np.full(4, step, dtype=np.float32))
    scene = {"t": 0.1 * step, "road": {"lanes": 3}} if step == 0 else {"t": 0.1 * step}
    return StepObs(sender="w0", episode=episode, step=step, obs=data, obs_shape=shape, reward=reward,
                   terminated=terminated, scene=scene, info={"distance_travelled": float(step)}, action_seq=seq)


def inflight(book: WorkerBook, seq: int, human: bool) -> InFlight:
    m = book.obs_msg
    assert m is not None
    return InFlight(seq=seq, step=m.step, obs=m.obs, obs_shape=m.obs_shape, action=[0.5, 0.5] if human else [0.1, 0.2],
                    a_rl=[0.1, 0.2], a_h=[0.5, 0.5] if human else None, du_rl=2.0, du_h=0.5 if human else None,
                    delta=int(human), source="human" if human else "rl", station="op-1" if human else "",
                    weight_version=7)


def test_book_matches_only_the_reply_to_its_command_and_keeps_the_road() -> None:
    book = WorkerBook("w0", 3, InterventionConfig())
    book.take_obs(obs_msg(0), np.zeros(4, np.float32))
    assert book.state == "decide" and book.road == {"lanes": 3}
    book.inflight, book.state = inflight(book, seq=11, human=False), "inflight"
    assert not book.answers(obs_msg(1, seq=10))  # another command's echo
    assert not book.answers(obs_msg(2, seq=11))  # wrong step
    assert not book.answers(obs_msg(1, seq=11, episode=4))  # wrong episode
    assert book.answers(obs_msg(1, seq=11))
    assert book.is_repeat_of_inflight(obs_msg(0))  # the worker re-published s_t
    book.take_obs(obs_msg(1, seq=11), np.ones(4, np.float32))
    assert book.scene_dict()["road"] == {"lanes": 3} and book.scene_dict()["t"] == 0.1


def test_transition_labels_and_onset_shaping_once_per_takeover() -> None:
    book = WorkerBook("w0", 3, InterventionConfig(threshold="fixed", tau_risk=1.0, r_p=-0.5))
    book.take_obs(obs_msg(0), np.zeros(4, np.float32))
    shaped, dec = [], Decoder(Transition)
    for step, human in enumerate([False, True, True, False, True]):
        book.inflight = inflight(book, seq=step + 1, human=human)
        book.state = "inflight"
        nxt = obs_msg(step + 1, seq=step + 1, reward=1.0)
        tr = make_transition("gate-0", book, nxt)
        assert isinstance(dec.decode(encode(tr)), Transition)  # valid on the wire
        assert (tr.worker, tr.episode, tr.step, tr.weight_version) == ("w0", 3, step, 7)
        assert tr.obs == book.obs_msg.obs and tr.next_obs == nxt.obs  # s_t, s_{t+1}
        assert tr.station == ("op-1" if human else "") and tr.delta == int(human)
        assert tr.info == {"distance_travelled": float(step + 1)}
        shaped.append(tr.reward_shaped)
        book.take_obs(nxt, np.zeros(4, np.float32))
    assert shaped == [1.0, 0.5, 1.0, 1.0, 0.5]  # Eq. (25): r_p at each onset only
