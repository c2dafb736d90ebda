"""Late binding (docs/protocol.md): while a person drives, the gate forwards each changed input
at once as an ActionCmd update and the paced worker applies it from its arrival on, within
the current step; the transition records the time-weighted action the ego was driven with.

Real processes on 127.0.0.1 (router, learner --no-train, gate with tau_risk = 0, one sim);
the person is a test-side StationClient of kind "human" whose accel flips every 37 ms,
out of phase with the 0.1 s steps."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from stack_helpers import RUN, Stack, decode_log, wait_until

from hiril.transport.keys import Keys
from hiril.transport.messages import Transition
from hiril.transport.session import Node
from hiril.transport.station import StationClient

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module", params=["gate", "local"])  # hiril.sim --inference: a person drives either kind
def stack(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("late") / "run", sims=1, stations=0, tau=0.0, time_limit_s=60.0,
               learner_args=("--no-train",), mode="peer", inference=request.param) as s:  # peer: direct links
        yield s


def test_person_inputs_apply_within_the_step_and_label_the_transition(stack: Stack) -> None:
    w = stack.watch
    person = StationClient(Node.connect(stack.endpoint, Keys(RUN), "station", "person"), operator="tester").start()
    try:
        person.set_input([0.0, 0.0], active=True)
        wait_until(lambda: person.lease is not None, 60, "the gate to lease the worker to the person")
        t0 = time.monotonic()
        flips = 0
        while time.monotonic() - t0 < 3.0:
            person.set_input([0.0, 0.5 if flips % 2 else -0.5], active=True)
            person.push()
            flips += 1
            time.sleep(0.037)
        worker = person.lease.worker if person.lease else "sim-0"
        person.handback()
    finally:
        person.close()
    cmds = [c for _, wid, c in w.commands() if wid == worker and c.station == "person"]
    updates = [c for c in cmds if c.update]
    assert updates, "the gate must forward changed inputs as updates"
    assert all(c.paced and c.source == "human" for c in updates)
    late = wait_until(lambda: w.latest(worker).get("human/late_inputs", 0), 10, "the worker's late-input count")
    assert late >= 5, late

    sent = wait_until(lambda: w.latest("gate-0").get("gate/transitions", 0), 10, "gate transitions")
    wait_until(lambda: w.latest("learner-0").get("learner/received", 0) >= sent, 30, "the learner to catch up")
    trs = [m for m in decode_log(stack.run_dir / "transitions.log")
           if isinstance(m, Transition) and m.station == "person" and m.source == "human"]
    assert trs
    mixed = [t for t in trs if abs(abs(t.action[1]) - 0.5) > 1e-3 and abs(t.action[1]) > 1e-6]
    # An input flipping every 37 ms changes within most 100 ms steps: their transitions carry
    # the time-weighted mean (strictly between -0.5 and 0.5), as the human label too.
    assert len(mixed) >= len(trs) // 3, [t.action for t in trs]
    assert all(t.action == t.action_h and -0.5 < t.action[1] < 0.5 for t in mixed)
