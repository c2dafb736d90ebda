"""The learner's rate limiter holds while the learner catches up and evaluates.

When a periodic evaluation is due, hiril.learner first makes every update the steps so far owe (as
hiril.train does before it evaluates), then evaluates. The gate lets the policy's steps go on once
the learner has said nothing for 10 s (a learner that died must not stop the workers for good), so
a catch-up that outlasts that without a word (or says ``limit`` false) sets the workers free while
the learner is still behind, and they step with old weights (docs/results/s0-lookahead, "The
placement, seeds 4-5"). Real router and sessions on loopback, the real LearnerService, its real
updates (made slower here, so that the catch-up takes seconds).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from stack_helpers import free_port
from wire_builders import rl_transition

from hiril.agents.options import LearnConfig
from hiril.learner.service import LearnerConfig, LearnerService
from hiril.router import start_router
from hiril.transport.codec import Decoder
from hiril.transport.keys import Keys
from hiril.transport.messages import LearnerProgress
from hiril.transport.session import Node

pytestmark = pytest.mark.timeout(180)

STEPS, LEARNING_STARTS, UPDATE_SLEEP_S = 200, 16, 0.02
MAX_SILENCE_S = 2.0
"""The longest the test lets the learner go without a word while it catches up: well under the
gate's 10 s, and well over a pass of its loop (8 updates) on a loaded machine. (The evaluation
speaks before each of its episodes.)"""


def test_the_learner_keeps_the_gate_holding_while_it_catches_up_before_an_evaluation(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(endpoint, timeout_s=30)
    node = Node.connect(endpoint, Keys("hold"), "learner", "learner-0")
    probe = Node.connect(endpoint, Keys("hold"), "station", "probe")
    try:
        progress = probe.subscribe(probe.keys.learner_progress, capacity=65536)
        svc = LearnerService(LearnerConfig(zenoh=endpoint, run_dir=tmp_path / "run", eval_every=1, eval_episodes=1,
                                           learn=LearnConfig(learning_starts=LEARNING_STARTS), tensorboard=False),
                             node)
        for t in range(STEPS):  # one episode whose steps owe their updates: none made yet
            svc.state.add(rl_transition(0, t, worker="sim-0", terminated=t == STEPS - 1))
        update = svc.state.agent.update
        update(svc.state.replay)  # the first update builds the optimizers (imports torch._dynamo): a run's is long past
        assert svc.state.episodes_done == 1 and svc.owed() == STEPS - LEARNING_STARTS

        def slow_update(replay):
            time.sleep(UPDATE_SLEEP_S)
            return update(replay)

        svc.state.agent.update = slow_update
        evaluate, eval_at = svc.periodic_eval, []

        def periodic_eval():
            eval_at.append(time.time_ns())
            return evaluate()

        svc.periodic_eval = periodic_eval
        t0 = time.time_ns()
        svc._episode_done()  # the catch-up, then the evaluation (run_once calls it when an episode ends)
        t1 = time.time_ns()
        assert svc.owed() < 1 and eval_at and (tmp_path / "run" / "eval.jsonl").exists()
        assert (eval_at[0] - t0) / 1e9 > 1.5 * MAX_SILENCE_S  # the catch-up took long enough for the check to fail

        time.sleep(0.5)  # the last messages arrive
        dec = Decoder(LearnerProgress)
        msgs = sorted((m for m in (dec.decode(it.payload) for it in progress.drain()) if isinstance(m, LearnerProgress)
                       and t0 <= m.t_ns <= t1), key=lambda m: m.t_ns)
        assert msgs, "no LearnerProgress while the learner caught up and evaluated"
        assert all(m.limit for m in msgs), "a LearnerProgress let the workers go before the evaluation was over"
        stamps = [t0] + [m.t_ns for m in msgs if m.t_ns <= eval_at[0]] + [eval_at[0]]
        silence = max(b - a for a, b in zip(stamps, stamps[1:])) / 1e9
        assert silence < MAX_SILENCE_S, f"the learner said nothing for {silence:.1f} s while it caught up"
        svc.close()
    finally:
        probe.close()
        node.close()
        router.stop()
