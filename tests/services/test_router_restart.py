"""The router is a failure like any other (issue 18 part 3).

A real stack (router, learner, gate, one sim worker, one expert station) on loopback; the
router is SIGKILLed, stays away for longer than the services' ``--router-lost-warn-s``, and a
new router starts on the same port. Every service stays up, keeps its state, says in its log
that the router was gone and back, counts the outage in its metrics, and the steps resume."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import pytest
from stack_helpers import TAU, Stack, decode_log, wait_until

from hiril.router import start_router
from hiril.transport.messages import Transition
from hiril.transport.service import RouterLink

WARN_S = 1.0  # the services' --router-lost-warn-s here
AWAY_S = 3.0  # how long the router stays dead (> WARN_S)
MODE = os.environ.get("HIRIL_TEST_ROUTER_MODE", "client")  # the services' session mode (peer: try by hand)


# (inference, tau_risk): the policy alone (tau out of reach: a local worker's steps cross no process
# boundary, so nothing but its Transitions tells the gate, which lost it, where it is), and with
# takeovers coming and going (a worker may be waiting for the gate's decision at the kill).
PLACES = [pytest.param(("local", 1e6), id="local-policy"),
          pytest.param(("local", TAU), id="local-takeovers", marks=pytest.mark.slow),
          pytest.param(("gate", TAU), id="gate-takeovers", marks=pytest.mark.slow)]


@pytest.fixture(scope="module", params=PLACES)
def stack(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    inference, tau = request.param
    # The learner's rate limiter off: after the outage it can hold the policy's steps while the
    # learner catches up on what the gate re-sends, a wait set by the machine's load, not the router
    # (with it on, steps resumed 33-45 s after the new router in two of four runs beside two trainings).
    with Stack(tmp_path_factory.mktemp("router") / "run", sims=1, stations=1, mode=MODE, tau=tau,
               inference=inference, learner_args=("--utd-slack", "None"),
               common_args=("--router-lost-warn-s", str(WARN_S))) as s:
        yield s


def transitions(stack: Stack) -> list[Transition]:
    path = stack.run_dir / "transitions.log"
    return [m for m in decode_log(path) if isinstance(m, Transition)] if path.exists() else []


def test_services_outlive_a_killed_router_and_the_steps_resume_on_a_new_one(stack: Stack) -> None:
    wait_until(lambda: len(transitions(stack)) >= 20, 60, "transitions before the kill")
    stack.router.proc.send_signal(signal.SIGKILL)
    stack.router.proc.wait(10)
    t_kill = time.time_ns()
    time.sleep(AWAY_S)
    stack.router = start_router(stack.endpoint, timeout_s=30)  # the same port; Stack.close stops it
    t_back, t_back_ns = time.monotonic(), time.time_ns()
    wait_until(lambda: sum(1 for t in transitions(stack) if t.t_ns > t_back_ns) >= 20, 60,
               "steps through the new router")
    print(f"{MODE}: {sum(1 for t in transitions(stack) if t_kill < t.t_ns <= t_back_ns)} steps logged while the "
          f"router was away; 20 more {time.monotonic() - t_back:.1f} s after the new one was ready")  # not asserted
    if stack.tau < 1.0:  # takeovers come and go: the station drives again through the new router
        wait_until(lambda: any(t.t_ns > t_back_ns and t.source == "human" and t.station == "op-0"
                               for t in transitions(stack)), 60, "a step op-0 drove through the new router")
    dead = {name: p.proc.poll() for name, p in stack.procs.items() if p.proc.poll() is not None}
    assert not dead, f"services exited on the router's loss: {dead}"
    # Each said so: the warning once the outage passed WARN_S, then the return.
    def said_so(name: str) -> bool:
        text = (stack.run_dir.parent / f"{name}.log").read_text(errors="replace")
        return "no Zenoh router at" in text and "Zenoh router back after" in text
    for name in ("learner", "gate", "sim-0", "op-0"):  # a peer may reach the new router after its steps resumed
        wait_until(lambda n=name: said_so(n), 30, f"{name}'s log to say the router was gone and is back")
    # Logged once: no (worker, episode, step) twice across the outage.
    keys = [(t.worker, t.episode, t.step) for t in transitions(stack)]
    assert len(keys) == len(set(keys))
    steps: dict[tuple[str, int], list[int]] = {}
    for w, ep, st in keys:
        steps.setdefault((w, ep), []).append(st)
    gaps = {k: sorted(set(range(max(v) + 1)) - set(v))[:10] for k, v in steps.items()
            if sorted(v) != list(range(len(v)))}
    assert not gaps, f"steps lost in the outage (worker, episode): missing steps {gaps}"


def test_metrics_count_the_outage_and_show_the_link_up_again(stack: Stack) -> None:
    # Runs after the restart above (module order): the test's own client reconnected too.
    def counted() -> bool:
        return all(stack.watch.latest(s).get("zenoh/router_outages", 0) >= 1
                   and stack.watch.latest(s).get("zenoh/router_connected") == 1.0
                   and stack.watch.latest(s).get("zenoh/router_lost_s") == 0.0
                   for s in ("learner-0", "gate-0", "sim-0", "op-0"))
    wait_until(counted, 30, "every service's metrics to show one outage and the link up")


class _FakeNode:  # RouterLink.check only logs with these; the thread is stopped at once
    role, ident, endpoint, closed = "gate", "gate-0", "tcp/127.0.0.1:1", False

    @staticmethod
    def on_close(_fn: object) -> None:
        pass

    class session:  # noqa: N801 - mimics zenoh.Session.info.routers_zid
        class info:  # noqa: N801
            @staticmethod
            def routers_zid() -> list[str]:
                return ["r"]


def test_router_link_warns_once_per_outage_past_the_threshold(caplog: pytest.LogCaptureFixture) -> None:
    link = RouterLink(_FakeNode(), lost_warn_s=2.0, poll_s=60)
    link.close()
    caplog.set_level("INFO", logger="hiril.transport.service")
    link.check(False, 10.0)
    link.check(False, 11.0)
    assert link.outages == 1 and not [r for r in caplog.records if r.levelname == "WARNING"]
    link.check(False, 12.5)
    link.check(False, 13.0)
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "no Zenoh router at tcp/127.0.0.1:1 for 2.5 s" in warnings[0]
    link.check(True, 14.0)
    assert "back after 4.0 s" in caplog.records[-1].getMessage() and caplog.records[-1].levelname == "WARNING"
    assert link.values()["zenoh/router_connected"] == 1.0 and link.values()["zenoh/router_lost_s"] == 0.0
    link.check(False, 20.0)  # a second, short outage: counted, logged at INFO only
    link.check(True, 20.5)
    assert link.outages == 2
    assert [r.levelname for r in caplog.records[-2:]] == ["INFO", "INFO"]


def test_closing_the_node_joins_its_router_watch_before_the_session_closes() -> None:
    """A watch thread still inside a zenoh call when the interpreter exits aborts the process
    ("FATAL: exception not rethrown", a service stopped by SIGTERM exiting -6): Node.close() stops and
    joins it first."""
    import zenoh

    from hiril.transport.keys import Keys
    from hiril.transport.session import Node

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("scouting/multicast/enabled", "false")
    node = Node(zenoh.open(cfg), Keys("t"), "gate", "gate-0")
    link = RouterLink(node, lost_warn_s=5.0, poll_s=0.01)
    time.sleep(0.1)  # the watch polls the session
    assert link._thread.is_alive()
    seen = []
    node.on_close(lambda: seen.append(link._thread.is_alive()))  # runs before the watch's own hook
    node.close()
    assert seen == [True] and not link._thread.is_alive() and node.closed


def test_router_lost_warn_s_must_be_positive() -> None:
    from hiril.transport.service import ServiceConfig

    with pytest.raises(ValueError, match="router_lost_warn_s"):
        ServiceConfig(router_lost_warn_s=0)
