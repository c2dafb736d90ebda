"""The "nothing lost" check (hiril.experiments.ledger) on hand-made ledgers and logs: one case per
class, the sim worker's ledger writer (hiril.sim.ledger) and the command line on real files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hiril.experiments.ledger import check, episodes_of
from hiril.sim.ledger import LedgerError, StepLedger, read_ledger
from hiril.transport.codec import encode
from hiril.transport.messages import EpisodeAbort, Transition
from hiril.transport.translog import TransitionLog

OBS = np.zeros(1, dtype=np.float32).tobytes()


def tr(w: str, e: int, s: int, t: float, terminated: bool = False) -> Transition:
    return Transition(sender="gate-0", worker=w, episode=e, step=s, obs=OBS, next_obs=OBS, obs_shape=[1],
                      action=[0.0, 0.0], action_rl=[0.0, 0.0], action_h=None, reward=0.0, reward_shaped=0.0,
                      terminated=terminated, truncated=False, du_rl=0.0, du_h=None, delta=0, source="rl",
                      t_ns=int(t * 1e9))


def episode(w: str, e: int, n: int, t0: float, end: str = "terminated", dt: float = 0.01) -> list[dict]:
    """Ledger records of episode e: a reset and n steps from t0; ``end`` terminated (on the last
    step), reset / stopped (an end record), or "" (none: killed)."""
    recs = [{"k": "reset", "w": w, "e": e, "t": t0}]
    for s in range(n):
        r = {"k": "step", "w": w, "e": e, "s": s, "t": t0 + dt * (s + 1)}
        if s == n - 1 and end == "terminated":
            r["end"] = "terminated"
        recs.append(r)
    if end in ("reset", "stopped"):
        recs.append({"k": "end", "w": w, "e": e, "steps": n, "end": end, "t": t0 + dt * (n + 1)})
    return recs


def delivered(w: str, e: int, steps: range | list[int], t0: float, last_terminal: bool = True,
              lag: float = 0.005) -> list[Transition]:
    """The Transitions of episode e's ``steps``, each finished ``lag`` after its ledger record (dt 0.01)."""
    steps = list(steps)
    return [tr(w, e, s, t0 + 0.01 * (s + 1) + lag, terminated=last_terminal and s == steps[-1]) for s in steps]


def opened(w: str, t: float) -> dict:
    return {"k": "open", "w": w, "pid": 1, "t": t}


def test_every_step_delivered_once_is_ok() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 5, 1.0), *episode("sim-0", 1, 3, 2.0)]
    log = delivered("sim-0", 0, range(5), 1.0) + delivered("sim-0", 1, range(3), 2.0)
    rep = check(recs, log, [])
    assert rep.counts["delivered"] == 8 and rep.produced == 8 and not rep.failed
    assert rep.episodes == {"terminated": 2}


def test_a_step_logged_twice_is_a_duplicate() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 5, 1.0)]
    log = delivered("sim-0", 0, range(5), 1.0)
    log.insert(3, tr("sim-0", 0, 1, 1.2))
    rep = check(recs, log, [])
    assert rep.counts["duplicated"] == 1 and rep.counts["delivered"] == 4 and rep.copies == 1 and rep.failed
    assert "step 1: logged 2 times" in rep.examples[0]


def test_a_gap_inside_an_episode_is_lost_whatever_the_learner_says() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 6, 1.0, end="reset"), *episode("sim-0", 1, 2, 3.0)]
    log = delivered("sim-0", 0, [0, 1, 3], 1.0, last_terminal=False) + delivered("sim-0", 1, range(2), 3.0)
    rows = [{"worker": "sim-0", "episode": 0, "extra": {"truncated": True, "end": "gate_lost"}}]
    rep = check(recs, log, rows)
    # step 2 is a hole (step 3 came); steps 4-5 are the tail the lost gate took with it
    assert rep.counts["lost"] == 1 and rep.counts["truncated:gate_lost"] == 2 and rep.failed
    assert "episode 0 step 2: missing" in rep.examples[0]


def test_the_tail_of_an_aborted_episode_is_explained_by_its_reason() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 4, 6, 1.0, end=""), opened("sim-0", 5.0),
            *episode("sim-0", 5, 2, 6.0)]
    log = [*delivered("sim-0", 4, range(5), 1.0, last_terminal=False),
           EpisodeAbort(sender="gate-0", worker="sim-0", episode=4, steps=5, t_ns=int(2e9)),
           *delivered("sim-0", 5, range(2), 6.0)]
    rep = check(recs, log, [])
    assert rep.counts["truncated:worker_lost"] == 1 and rep.counts["delivered"] == 7 and not rep.failed
    assert rep.episodes == {"killed": 1, "terminated": 1}
    # With the faults of the run: the worker's death between its last step and its restart explains it ...
    assert not check(recs, log, [], faults=[{"t": 3.0, "service": "sim-0", "kind": "kill"}]).failed
    assert not check(recs, log, [], faults=[{"t": 3.0, "service": "router", "kind": "kill"}]).failed
    # ... a pause, another service's death or one after the worker was back does not.
    for f in ({"t": 3.0, "service": "sim-0", "kind": "pause"}, {"t": 3.0, "service": "learner", "kind": "kill"},
              {"t": 9.0, "service": "sim-0", "kind": "kill"}):
        rep = check(recs, log, [], faults=[f])
        assert rep.counts["lost"] == 1 and rep.failed, f
        assert "no fault of worker/router accounts for it" in rep.examples[0]


def test_a_gate_lost_tail_longer_than_what_is_in_flight_is_lost() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 20, 1.0), *episode("sim-0", 1, 2, 5.0)]
    rows = [{"worker": "sim-0", "episode": 0, "extra": {"truncated": True, "end": "gate_lost"}}]
    short = delivered("sim-0", 0, range(18), 1.0, last_terminal=False) + delivered("sim-0", 1, range(2), 5.0)
    rep = check(recs, short, rows, faults=[{"t": 1.2, "service": "gate", "kind": "kill"}])
    assert rep.counts["truncated:gate_lost"] == 2 and rep.longest_tail == 2 and not rep.failed
    # e.g. a learner that lost the terminal steps: the learner calls the episode gate_lost ...
    assert check(recs, short, rows, faults=[]).counts["lost"] == 2  # ... but no gate died
    long = delivered("sim-0", 0, range(10), 1.0, last_terminal=False) + delivered("sim-0", 1, range(2), 5.0)
    rep = check(recs, long, rows, max_in_flight=3)
    assert rep.counts["lost"] == 10 and "(> --max-in-flight 3)" in rep.examples[0]


def test_an_episode_the_learner_never_heard_of_and_a_reused_episode_number() -> None:
    # sim-1 is killed right after its first step of episode 7 (the gate had nothing of it to abort); the
    # restarted worker is given episode 7 again. A reset by a new gate works the same way.
    recs = [opened("sim-1", 0.0), *episode("sim-1", 7, 1, 1.0, end=""), opened("sim-1", 3.0),
            *episode("sim-1", 7, 4, 4.0, end="reset"), *episode("sim-1", 8, 2, 8.0, end="reset"),
            *episode("sim-1", 9, 2, 9.0)]
    log = delivered("sim-1", 7, range(4), 4.0, last_terminal=False) + delivered("sim-1", 9, range(2), 9.0)
    rows = [{"worker": "sim-1", "episode": 7, "extra": {"truncated": True, "end": "gate_lost"}}]
    rep = check(recs, log, rows)
    assert rep.counts["unsent:killed"] == 1 and rep.counts["unsent:reset"] == 2 and rep.counts["delivered"] == 6
    assert not rep.failed
    faults = [{"t": 2.0, "service": "sim-1", "kind": "kill"}, {"t": 8.5, "service": "gate", "kind": "term"}]
    assert not check(recs, log, rows, faults=faults).failed
    assert check(recs, log, rows, faults=faults[:1]).counts["lost"] == 2  # episode 8's reset: no gate died
    # The same step of the same episode produced twice and logged twice is delivered twice, once each.
    twice = [tr("sim-1", 7, 0, 1.5), *log]
    assert check(recs, twice, rows).counts["delivered"] == 7


def test_the_last_steps_in_flight_at_the_end() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 3, 1.0), *episode("sim-0", 1, 5, 20.0, end="stopped"),
            opened("sim-1", 0.0), *episode("sim-1", 0, 30, 1.0, end="stopped")]
    # the learner stopped at ~20.05 s: sim-0's steps 3-4 of episode 1 and everything of sim-1 after
    # step 9 (taken at 1.1 s, long before) did not reach it
    log = delivered("sim-0", 0, range(3), 1.0) + delivered("sim-1", 0, range(10), 1.0, last_terminal=False)
    log += delivered("sim-0", 1, range(3), 20.0, last_terminal=False)
    rep = check(recs, log, [], end_margin_s=2.0)
    assert rep.counts["in_flight_end"] == 2
    assert rep.counts["lost"] == 20 and "sim-1 episode 0 steps 10-29 (20)" in rep.examples[0]
    # A learner still alive 10 s later (its last stats row, or its stop in the faults) did not get them: lost.
    assert check(recs, log, [], learner_end=30.0).counts["lost"] == 22
    stops = [{"t": 30.0, "service": "learner", "kind": "stop"}, {"t": 29.0, "service": "sim-0", "kind": "stop"}]
    assert check(recs, log, [], faults=stops).counts["lost"] == 22


def test_an_episode_number_given_again_after_its_steps_were_logged_is_lost() -> None:
    # A gate and the worker restarted together: the new worker starts at episode 0, the new gate (no
    # history) takes that number, and the learner drops its steps as re-sent ones (it logged 0-2).
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 3, 1.0), opened("sim-0", 5.0), *episode("sim-0", 0, 5, 6.0),
            *episode("sim-0", 1, 2, 7.0)]
    log = delivered("sim-0", 0, range(3), 1.0) + delivered("sim-0", 0, [3, 4], 6.0) + delivered("sim-0", 1, [0, 1], 7.0)
    rep = check(recs, log, [])
    assert rep.reused == 1 and rep.counts["lost"] == 3 and rep.counts["delivered"] == 7 and rep.failed
    assert "sim-0 episode 0 produced 2 times, again after 3 steps of it were logged" in rep.examples[0]


def test_a_logged_step_no_ledger_produced() -> None:
    recs = [opened("sim-0", 0.0), *episode("sim-0", 0, 2, 1.0)]
    log = delivered("sim-0", 0, range(2), 1.0) + [tr("sim-0", 0, 5, 1.5), tr("sim-9", 0, 0, 1.5)]
    rep = check(recs, log, [])
    assert rep.counts["not_in_ledger"] == 1 and rep.failed  # sim-9 has no ledger: not judged
    assert rep.produced == 2


def test_the_workers_ledger_records_steps_and_how_episodes_end(tmp_path: Path) -> None:
    path = tmp_path / "sim-0.ledger"
    led = StepLedger(path, "sim-0")
    led.reset(0)
    led.reset(3)  # a gate moved it on before any step: no end record
    led.step(3, 0, False, False)
    led.step(3, 1, False, False)
    led.reset(4)  # mid-episode: a new gate
    led.step(4, 0, False, True)
    led.reset(5)
    led.step(5, 0, False, False)
    led.close()  # SIGTERM mid-episode
    recs = list(read_ledger(path))
    assert [r["k"] for r in recs] == ["open", "reset", "reset", "step", "step", "end", "reset", "step", "reset",
                                      "step", "end"]
    assert recs[5] == {**recs[5], "e": 3, "steps": 2, "end": "reset"} and recs[-1]["end"] == "stopped"
    assert recs[7]["end"] == "truncated" and all(r["t"] > 1e9 for r in recs)
    eps = episodes_of(recs)
    assert [(e.episode, sorted(e.steps), e.end) for e in eps] == [(3, [0, 1], "reset"), (4, [0], "truncated"),
                                                                  (5, [0], "stopped")]


def test_a_torn_last_line_is_tolerated_and_cut_before_the_next_append(tmp_path: Path) -> None:
    path = tmp_path / "sim-0.ledger"
    led = StepLedger(path, "sim-0")
    led.reset(0)
    led.step(0, 0, False, False)
    os.close(led._fd)  # a SIGKILL mid-write: half a line
    with open(path, "ab") as fh:
        fh.write(b'{"k":"step","w":"sim-0","e":0,"s":1,"t":17')
    assert [r["k"] for r in read_ledger(path)] == ["open", "reset", "step"]
    led = StepLedger(path, "sim-0")  # the restarted worker
    led.reset(1)
    led.close()
    assert [r["k"] for r in read_ledger(path)] == ["open", "reset", "step", "open", "reset"]
    eps = episodes_of(list(read_ledger(path)))
    assert [(e.episode, e.end) for e in eps] == [(0, "killed")]
    with open(path, "ab") as fh:  # garbage inside the file is not a torn line
        fh.write(b"not json\n")
    led = StepLedger(path, "sim-0")
    led.close()
    with pytest.raises(LedgerError, match="line 6: not JSON"):
        list(read_ledger(path))


def _run_dir(tmp_path: Path, msgs: list, rows: list[dict]) -> Path:
    run = tmp_path / "run"
    log = TransitionLog(run / "transitions.log")
    for m in msgs:
        log.append(encode(m))
    log.close()
    (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return run


def test_the_command_line_on_files_exits_1_on_a_loss(tmp_path: Path) -> None:
    ledger = tmp_path / "sim-0.ledger"
    ledger.write_text("".join(json.dumps(r) + "\n" for r in [opened("sim-0", 0.0), *episode("sim-0", 0, 4, 1.0)]))
    faults = tmp_path / "faults.jsonl"
    faults.write_text("")
    cmd = [sys.executable, "-m", "hiril.experiments.ledger"]

    def run(msgs: list) -> subprocess.CompletedProcess:
        rd = _run_dir(tmp_path / str(len(msgs)), msgs, [])
        return subprocess.run([*cmd, str(rd), "--ledgers", str(ledger), "--faults", str(faults)],
                              capture_output=True, text=True, timeout=120)

    ok = run(delivered("sim-0", 0, range(4), 1.0))
    assert ok.returncode == 0, ok.stderr
    out = json.loads(ok.stdout.strip().splitlines()[-1])
    assert out["delivered"] == 4 and out["lost"] == 0 and out["duplicated"] == 0 and out["faults_checked"]
    bad = run(delivered("sim-0", 0, [0, 2, 3], 1.0))
    assert bad.returncode == 1 and json.loads(bad.stdout.strip().splitlines()[-1])["lost"] == 1
    assert "sim-0 episode 0 step 1: missing" in bad.stdout
    missing = subprocess.run([*cmd, str(tmp_path / "nowhere"), "--ledgers", str(ledger)], capture_output=True,
                             text=True, timeout=120)
    assert missing.returncode == 2 and "no transition log" in missing.stderr
