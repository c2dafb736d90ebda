"""A gate with --hold-dir loses nothing it holds when it is killed: real router, learner, gate,
one sim and one expert station on 127.0.0.1. The learner is stopped (an upgrade, say), the gate
holds and spools what it finishes, the gate is SIGKILLed, a new gate of the run starts on the
same --hold-dir and recovers the spool, the learner comes back and gets all of it."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from stack_helpers import TAU, Stack, decode_log, wait_until

from hiril.transport.messages import Transition

pytestmark = pytest.mark.timeout(300)


def test_killed_gate_with_hold_dir_hands_its_backlog_to_the_next_gate(tmp_path: Path) -> None:
    hold = tmp_path / "hold"
    gate_args = ["--threshold", "fixed", "--tau-risk", str(TAU), "--max-wait-s", "0.3", "--hold-dir", str(hold)]
    with Stack(tmp_path / "run", sims=1, stations=1) as stack:
        w = stack.watch
        stack.procs["gate"].stop()
        stack.start("gate", "hiril.gate", gate_args)
        wait_until(lambda: w.latest("learner-0").get("learner/received", 0) > 20, 60, "transitions through the gate")
        t_learner = time.time_ns()  # the gate holds from when the learner's token goes, early in its shutdown
        assert stack.procs["learner"].stop(timeout_s=60) == 0  # graceful: all it got is logged (slow when loaded)
        held = wait_until(lambda: (h := w.latest("gate-0").get("gate/held", 0)) >= 100 and h, 60,
                          "the gate to hold 100 transitions")
        spool = hold / "held-svc.log"
        assert spool.exists() and spool.stat().st_size > 100 * 500  # on disk, not only in memory
        stack.procs["gate"].kill()  # SIGKILL: no chance to save anything
        t_kill = time.time_ns()
        n_before = sum(1 for m in decode_log(stack.run_dir / "transitions.log") if isinstance(m, Transition))

        # A second gate on the same --hold-dir while the first still ran would have been refused
        # (flock); now the lock died with the process.
        stack.start("gate", "hiril.gate", gate_args)
        recovered = wait_until(lambda: w.latest("gate-0").get("gate/spool_recovered", 0), 60,
                               "the new gate to report what it recovered")
        assert recovered >= held
        stack.start("learner", "hiril.learner", stack.learner_args)

        def backlog() -> list[Transition]:
            got = [m for m in decode_log(stack.run_dir / "transitions.log")[n_before:] if isinstance(m, Transition)]
            return [t for t in got if t.t_ns < t_kill]  # the old gate's: what it held
        got = wait_until(lambda: (b := backlog()) and len(b) >= recovered and b, 60,
                         "the learner to log the spooled backlog")
        assert all(t.t_ns > t_learner for t in got)
        keys = [(t.worker, t.episode, t.step) for t in got]
        assert len(keys) == len(set(keys))  # nothing twice
        assert keys == sorted(keys)  # in the order they were made
        # Nothing of the run before the kill is missing: every episode's steps run from 0 without a
        # gap (the learner's graceful stop included: it withdraws its token before it checkpoints,
        # and what was already on its way is logged). The last one is cut where the kill cut it.
        steps: dict[tuple[str, int], list[int]] = {}
        for t in decode_log(stack.run_dir / "transitions.log"):
            if isinstance(t, Transition) and t.t_ns < t_kill:
                steps.setdefault((t.worker, t.episode), []).append(t.step)
        gaps = {k: v for k, v in steps.items() if v != list(range(len(v)))}
        assert not gaps, {k: (v[0], len(v), v[-1]) for k, v in gaps.items()}
        wait_until(lambda: w.latest("gate-0").get("gate/held", 1) == 0, 30, "the backlog to drain")
        assert spool.exists() and spool.stat().st_size == 8  # emptied (just the magic) once sent
