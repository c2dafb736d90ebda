"""hiril.experiments.collisions: each training collision is classed by who drove it and the steps since
the last handback, from a transition log as hiril.train and hiril.learner write it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from wire_builders import rl_transition

from hiril.experiments.collisions import CLASSES, anatomy, classify
from hiril.transport.codec import encode
from hiril.transport.messages import EpisodeAbort
from hiril.transport.translog import TransitionLog


def test_classify_by_who_drove_the_colliding_step_and_the_steps_since_the_handback() -> None:
    h, p = True, False
    assert classify([p, p, h]) == "human"
    assert classify([h, h, p]) == "after_handback_1_5"  # the colliding step is the first after the handback
    assert classify([h] + [p] * 5) == "after_handback_1_5"
    assert classify([h] + [p] * 6) == "after_handback_6_10"
    assert classify([h] + [p] * 10) == "after_handback_6_10"
    assert classify([p, h] + [p] * 11) == "after_handback_11_30"
    assert classify([h] + [p] * 31) == "after_handback_over_30"
    assert classify([p] * 40) == "no_takeover"


def _episode(log: TransitionLog, worker: str, episode: int, taken: list[bool], collided: bool) -> None:
    for t, x in enumerate(taken):
        last = t == len(taken) - 1
        log.append(encode(rl_transition(
            episode, t, worker=worker, source="human" if x else "rl", delta=int(x), station="op" if x else "",
            action_h=[0.0, 0.0] if x else None, du_h=0.0 if x else None, du_rl=0.5 if last else 0.1,
            terminated=last and collided, truncated=last and not collided,
            info={"collision": bool(last and collided)})))


def test_anatomy_of_a_logged_run(tmp_path: Path) -> None:
    log = TransitionLog(tmp_path / "transitions.log")
    _episode(log, "w0", 0, [False, True, True, False, False], True)  # 2 steps after a handback
    _episode(log, "w0", 1, [True] * 4, True)  # the operator drove into it
    _episode(log, "w0", 2, [True, False, False], False)  # a handback, no collision
    _episode(log, "w1", 0, [False] * 3, True)  # another worker's episode 0: no takeover at all
    _episode(log, "w1", 1, [True, False], True)  # aborted by the learner: left out
    log.append(encode(EpisodeAbort(sender="gate-0", worker="w1", episode=1, steps=2, reason="worker_lost")))
    _episode(log, "w0", 150, [False, True, False], True)  # beyond --episodes
    log.close()
    a = anatomy(tmp_path, (0, 100))
    assert a["episodes_seen"] == 4 and a["collisions"] == 3
    assert a["classes"] == {**dict.fromkeys(CLASSES, 0), "after_handback_1_5": 1, "human": 1, "no_takeover": 1}
    assert a["handbacks"] == 2 and a["handbacks_followed_by_collision"] == 1 and a["within_grace"] == 1
    # DU of the policy's steps among the last 5 before its collisions (0.5 at the colliding step):
    # w0 episode 0's steps 0, 3, 4 and w1 episode 0's steps 0, 1, 2
    assert a["du_rl_last5_before_policy_collisions"] == pytest.approx((0.1 + 0.1 + 0.5) * 2 / 6)
    cli = subprocess.run([sys.executable, "-m", "hiril.experiments.collisions", str(tmp_path), "--out",
                          str(tmp_path / "c.json")], capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0, cli.stderr
    assert json.loads(cli.stdout.strip().splitlines()[-1])["total"]["collisions"] == 3
    bad = subprocess.run([sys.executable, "-m", "hiril.experiments.collisions", str(tmp_path / "nope")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "transitions.log not found" in bad.stderr
