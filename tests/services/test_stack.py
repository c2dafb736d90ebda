"""The distributed stack end to end over a real router on 127.0.0.1 (see conftest.Stack):
2 sim workers + 2 simulated stations + gate + learner. Tests run in file order on one
stack (starting it costs most of the time); each wait is bounded. The whole file runs twice,
once per placement of a_RL and DU (hiril.sim --inference gate | local)."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from stack_helpers import RUN, TAU, Stack, decode_log, wait_until

from hiril.metrics import EpisodeRecorder
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import Keys
from hiril.transport.messages import (
    SCHEMA_VERSION,
    EpisodeAbort,
    Intention,
    OperatorInput,
    Roster,
    StationStatus,
    Transition,
)
from hiril.transport.session import Node
from hiril.transport.station import StationClient

pytestmark = pytest.mark.timeout(400)


# gate placement in the slow set (CI runs it): local, the default, keeps the default run under its 20 minutes
@pytest.fixture(scope="module", params=[pytest.param("gate", marks=pytest.mark.slow), "local"])
def stack(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    with Stack(tmp_path_factory.mktemp("stack") / "run", inference=request.param) as s:
        yield s


def transitions(stack: Stack) -> list[Transition]:
    return [m for m in decode_log(stack.run_dir / "transitions.log") if isinstance(m, Transition)]


def episodes(stack: Stack) -> list[dict]:
    p = stack.run_dir / "episodes.jsonl"
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()] if p.exists() else []


def test_a_watched_worker_gets_the_policys_intention_while_the_policy_drives(stack: Stack) -> None:
    """The console's view (hiril.gate.intention): a station that watches sim-0 gets its Intention
    also on steps the policy drives at simulation speed; a local worker sends the gate a view of
    such a step now and then, since those steps never reach the gate otherwise. First in the file:
    later, trained weights put DU above the fixed tau on most steps and the stations drive."""
    node = Node.connect(stack.endpoint, Keys(RUN), "station", "viewer")
    q = node.subscribe(node.keys.intention("sim-0"), capacity=4096)
    viewer = StationClient(node, operator="viewer")
    viewer.set_ready(False)  # it watches only: no takeover is given to it
    local0 = stack.watch.latest("sim-0").get("sim/local_steps", 0.0)
    viewer.set_watch("sim-0")
    viewer.start()
    dec, got = Decoder(Intention), []

    def policy_driven() -> list[Intention]:  # of a step the policy drove
        got.extend(m for m in (dec.decode(i.payload) for i in q.drain()) if not isinstance(m, Rejected))
        trs = {(t.episode, t.step): t for t in transitions(stack) if t.worker == "sim-0"}
        return [i for i in got if (i.episode, i.step) in trs and trs[i.episode, i.step].source == "rl"]
    try:
        try:
            wait_until(lambda: len(policy_driven()) >= 3, 90, "intentions of steps the policy drove", poll_s=0.5)
        except AssertionError as exc:
            mine = {k: v for k, v in stack.watch.latest("sim-0").items() if k.startswith("sim/")}
            raise AssertionError(f"{exc}: {len(got)} intentions of sim-0 in all, its metrics {mine}") from None
        if stack.inference == "local":
            # A local worker's steps reach the gate as takeover requests (DU over tau: the gate answers
            # "rl", no station being ready) or, the steps it drives without asking, as views, now and
            # then. Which ones the intentions above came from depends on the weights' DU; but once it
            # drove steps itself while watched, it must have sent views of them. Its metrics go out once
            # a second (ServiceConfig.metrics_every_s): read a snapshot made after the intentions came.
            time.sleep(2.5)
            m = stack.watch.latest("sim-0")
            if m.get("sim/local_steps", 0.0) - local0 > 300:  # well past the watch taking effect
                assert m.get("sim/views", 0.0) > 0, {k: v for k, v in m.items() if k.startswith("sim/")}
    finally:
        viewer.close()
        node.close()


def test_rejected_messages_are_counted_in_gate_metrics(stack: Stack) -> None:
    w = stack.watch
    wait_until(lambda: w.latest("gate-0").get("gate/transitions", 0) > 0, what="the gate to run")
    keys, node = Keys(RUN), stack.node
    node.announce()  # "intruder" is a known station ...
    roster = node.subscribe(keys.roster, capacity=64)
    status = StationStatus(sender="intruder", operator="x", kind="expert", ready=False)  # ... that takes no takeovers

    def registered() -> bool:
        # The status may reach the gate before the token does (then it is rejected as from an unknown
        # sender): re-send it, as a station does, until the gate's roster lists the intruder.
        node.publish(keys.station_status("intruder"), status)
        rosters = [Decoder(Roster).decode(it.payload) for it in roster.drain()]
        return any(s.station == "intruder" for r in rosters if not isinstance(r, Rejected) for s in r.stations)

    wait_until(registered, 10, "the gate to list the intruder station", poll_s=0.2)
    before = w.latest("gate-0")
    key = keys.station_input("intruder")
    node.publish(key, OperatorInput(sender="intruder", worker="sim-0", epoch=1, seq=1, action=[0.0, 0.0],
                                    schema=SCHEMA_VERSION + 1))
    node.publish(key, b"\xc1 not msgpack")
    node.publish(key, OperatorInput(sender="intruder", worker="sim-0", epoch=1, seq=2, action=[math.nan, 0.0]))
    node.publish(key, OperatorInput(sender="intruder", worker="sim-0", epoch=1, seq=3, action=[3.0, 0.0]))
    node.publish(key, OperatorInput(sender="intruder", worker="sim-0", epoch=10_000, seq=4, action=[0.0, 0.0]))
    with Node.connect(stack.endpoint, keys, "station", "ghost") as ghost:  # no liveliness token
        ghost.publish(keys.station_input("ghost"), OperatorInput(sender="ghost", worker="sim-0", epoch=1, seq=1,
                                                                 action=[0.0, 0.0]))
        time.sleep(0.3)
    reasons = ["schema_version", "undecodable", "non_finite", "out_of_range", "not_holder", "unknown_sender"]

    def counted() -> bool:
        now = w.latest("gate-0")
        return all(now.get(f"transport/rejected/{r}", 0) >= before.get(f"transport/rejected/{r}", 0) + 1
                   for r in reasons)

    wait_until(counted, 20, "every rejection to show in the gate's metrics")
    now = w.latest("gate-0")
    for r in ["schema_version", "undecodable", "non_finite", "out_of_range", "unknown_sender"]:
        assert now[f"transport/rejected/{r}"] == before.get(f"transport/rejected/{r}", 0) + 1, r
    assert now["transport/rejected/total"] >= before.get("transport/rejected/total", 0) + 6


def test_two_workers_reach_learner_labelled_and_weights_flow_back(stack: Stack) -> None:
    w = stack.watch

    def enough() -> bool:
        v = w.latest("learner-0")
        if not (all(v.get(f"learner/from/sim-{i}/{s}", 0) >= 20 for i in (0, 1) for s in ("rl", "human"))
                and w.latest("gate-0").get("weights/version", 0) >= 2 and v.get("learner/episodes", 0) >= 4):
            return False
        newer = {t.worker for t in transitions(stack) if t.weight_version >= 1}  # acted on with new weights
        return newer == {"sim-0", "sim-1"}
    wait_until(enough, 150, "human and RL transitions from both workers, two weight versions at the gate and "
               "transitions of both acted on with them", poll_s=0.5)
    trs = transitions(stack)
    assert {t.worker for t in trs} == {"sim-0", "sim-1"}
    for t in trs:
        if t.source == "human":
            assert t.station in ("op-0", "op-1") and t.delta == 1 and t.action == t.action_h and t.du_h is not None
        elif t.source == "rl":
            assert t.station == "" and t.delta == 0 and t.action == t.action_rl and t.action_h is None
        else:
            assert t.source == "fallback" and t.delta == 0 and t.action == t.action_h
    assert {t.station for t in trs if t.source == "human"} == {"op-0", "op-1"}
    learner = w.latest("learner-0")  # its update stats use the embedded trainer's names (train/...)
    assert learner.get("train/n_updates", 0) > 0 and "train/critic_loss" in learner
    assert not any(k.startswith("train/train/") for k in learner)
    for wid in ("sim-0", "sim-1"):  # weights flow back: versions rise, never fall, per worker
        vs = [t.weight_version for t in trs if t.worker == wid]
        assert vs == sorted(vs) and vs[-1] >= 1
    # No step lost or repeated: each (worker, episode) is steps 0..n-1.
    by_ep: dict[tuple[str, int], list[int]] = {}
    for t in trs:
        by_ep.setdefault((t.worker, t.episode), []).append(t.step)
    for k, steps in by_ep.items():
        assert steps == list(range(len(steps))), k


def test_sim_workers_send_the_training_view(stack: Stack) -> None:
    """Each episode's observations hide the vehicles beyond its sensing range (hiril.sim's default
    --sensor-range 0 60, the trainer's), drawn from the worker's episode seed."""
    from hiril.env.observation import EGO_FEATURES, VEHICLE_FEATURES
    from hiril.env.training_view import TrainingView
    from hiril.sim.worker import episode_seed

    trs = transitions(stack)
    fewer_at_reset = 0
    ranges: dict[tuple[str, int], float] = {}  # (worker, episode) -> its sensing range
    for t in trs:
        if (t.worker, t.episode) not in ranges:
            ranges[t.worker, t.episode] = TrainingView((0.0, 60.0), 0.0, 0).reset(
                episode_seed(int(t.worker[-1]), t.episode))
        r = ranges[t.worker, t.episode]
        slots = np.frombuffer(t.obs, dtype="<f4")[EGO_FEATURES:].reshape(-1, VEHICLE_FEATURES)
        present = slots[:, 0] > 0.5
        assert (np.hypot(slots[present, 1], slots[present, 2]) * 30.0 <= r + 1e-4).all(), (t.worker, t.episode, r)
        fewer_at_reset += t.step == 0 and present.sum() < 5  # S0 fills five roles at reset (none right behind)
    assert fewer_at_reset > 0


def test_episode_metrics_match_embedded_definitions_and_sim_view(stack: Stack) -> None:
    trs, eps = transitions(stack), episodes(stack)
    assert len(eps) >= 4
    for e in eps[:20]:  # the learner's rows are hiril.metrics.EpisodeRecorder over the delivered steps
        rows = [t for t in trs if t.worker == e["worker"] and t.episode == e["episode"]]
        rec = EpisodeRecorder(e["episode"], e["worker"])
        for t in rows:
            rec.step(t.reward, t.reward_shaped - t.reward, bool(t.delta), t.info, fallback=t.source == "fallback")
        m = rec.finish().to_dict()
        for k in ("steps", "reward", "shaped_reward", "human_steps", "takeovers", "fallback_steps", "distance_m",
                  "success", "collision", "timeout"):
            assert m[k] == pytest.approx(e[k]), (k, e)
        assert e["shaped_reward"] == pytest.approx(e["reward"] - 1.0 * e["takeovers"])  # Eq. (25), r_p = -1
    # ... and they agree with what each sim worker itself counted for its finished episodes.
    def matched() -> int:
        n, eps = 0, episodes(stack)
        for wid in ("sim-0", "sim-1"):
            for m in stack.watch.history(wid):
                v = m.values
                if "rollout/last_episode" not in v:
                    continue
                row = [e for e in eps if e["worker"] == wid and e["episode"] == int(v["rollout/last_episode"])]
                if row:
                    n += 1
                    assert row[0]["steps"] == int(v["rollout/last_steps"])
                    assert row[0]["reward"] == pytest.approx(v["rollout/last_reward"], rel=1e-6, abs=1e-6)
                    assert row[0]["distance_m"] == pytest.approx(v["rollout/last_distance_m"], rel=1e-6, abs=1e-6)
        return n
    wait_until(lambda: matched() >= 3, 60, "3 finished episodes counted by both the workers and the learner")


def test_killing_and_restarting_a_sim_worker(stack: Stack) -> None:
    w = stack.watch

    def mid_episode() -> bool:  # kill well inside an episode, so that it has steps to end
        mine = [t for t in transitions(stack) if t.worker == "sim-1"]
        return bool(mine) and 3 <= mine[-1].step <= 30 and not (mine[-1].terminated or mine[-1].truncated)
    wait_until(mid_episode, 30, "sim-1 to be a few steps into an episode", poll_s=0.01)
    stack.procs["sim-1"].kill()
    t_kill = time.time()
    wait_until(lambda: w.latest("gate-0").get("gate/workers") == 1 and w.history("gate-0")[-1].t_ns > t_kill * 1e9,
               20, "the gate to drop sim-1")

    def closed() -> list:  # sim-1's last record once its episode is closed: a terminal step or an abort
        recs = [m for m in decode_log(stack.run_dir / "transitions.log") if m.worker == "sim-1"]
        last = recs[-1]
        return [last] if isinstance(last, EpisodeAbort) or last.terminated or last.truncated else []
    last = wait_until(closed, 20, "sim-1's open episode to be closed in the learner's log")[0]
    if isinstance(last, EpisodeAbort):  # the usual case: killed mid-episode
        ab = last
        steps = [t.step for t in transitions(stack) if t.worker == "sim-1" and t.episode == ab.episode]
        assert ab.steps == len(steps) and steps == list(range(ab.steps))
        row = wait_until(lambda: [e for e in episodes(stack) if e["worker"] == "sim-1" and e["episode"] == ab.episode],
                         20, "the learner to record the aborted episode")[0]
        assert row["extra"]["truncated"] is True and row["extra"]["end"] == "worker_lost" and row["steps"] == ab.steps
    # else the episode ended on its own in the milliseconds before the kill: nothing was left open.
    n0 = sum(v for k, v in w.latest("learner-0").items() if k.startswith("learner/from/sim-0/"))
    wait_until(lambda: sum(v for k, v in w.latest("learner-0").items()
                           if k.startswith("learner/from/sim-0/")) > n0 + 20,
               60, "sim-0 to go on alone")
    stack.start_sim("sim-1")  # rejoin with the same id
    wait_until(lambda: [t for t in transitions(stack) if t.worker == "sim-1" and t.episode > last.episode
                        and t.t_ns > t_kill * 1e9], 60, "sim-1 to rejoin and deliver transitions")
    later = sorted({t.episode for t in transitions(stack) if t.worker == "sim-1" and t.t_ns > t_kill * 1e9})
    assert later[0] == last.episode + 1  # the episode count carries on


def test_killed_gate_restarts_and_the_workers_go_on(stack: Stack) -> None:
    before = transitions(stack)
    last_ep = {wid: max(t.episode for t in before if t.worker == wid) for wid in ("sim-0", "sim-1")}
    stack.procs["gate"].kill()
    t_kill = time.time_ns()
    stack.start("gate", "hiril.gate", ["--threshold", "fixed", "--tau-risk", str(TAU), "--max-wait-s", "0.3"])

    def both_back() -> bool:
        new = [t for t in transitions(stack) if t.t_ns > t_kill]
        return all(sum(1 for t in new if t.worker == wid) >= 10 for wid in ("sim-0", "sim-1"))
    wait_until(both_back, 60, "both workers to deliver through the new gate")
    new = [t for t in transitions(stack) if t.t_ns > t_kill]
    if stack.inference == "local":
        _local_episodes_survive_the_gate(stack, t_kill, new)
        return
    for wid in ("sim-0", "sim-1"):
        mine = [t for t in new if t.worker == wid]
        assert min(t.episode for t in mine) > last_ep[wid]  # no episode number is reused
        assert mine[0].step == 0
    # No episode is left open at the learner: the ones the kill cut off (the old gate sent no
    # EpisodeAbort) end truncated, "gate_lost", once the worker's next episode arrives.
    old = [t for t in transitions(stack) if t.t_ns <= t_kill]
    last = {(t.worker, t.episode): t for t in old}  # the log is in delivery order
    rows = {(r["worker"], r["episode"]): r for r in episodes(stack)}
    assert set(last) <= set(rows), sorted(set(last) - set(rows))
    latest = [max(k for k in last if k[0] == wid) for wid in ("sim-0", "sim-1")]  # what the kill met
    cut = [k for k in latest if not (last[k].terminated or last[k].truncated)]
    assert cut, "the kill cut off no episode"  # both workers between two episodes: a reset is one step
    for k in cut:
        # with the look-ahead on (--lookahead-steps N or auto) the row also counts the steps it gave a station
        extra = {x: v for x, v in rows[k]["extra"].items() if x != "lookahead_steps"}
        assert extra == {"truncated": True, "end": "gate_lost"}, rows[k]
        assert rows[k]["steps"] == sum(1 for t in old if (t.worker, t.episode) == k)
    wait_until(lambda: stack.watch.latest("learner-0").get("learner/episodes_cut", 0) >= len(cut), 10,
               "the learner's metrics to count the cut episodes")


def _local_episodes_survive_the_gate(stack: Stack, t_kill: int, new: list[Transition]) -> None:
    """A worker that infers locally keeps its episode: the new gate takes it on where the worker is
    (the Transitions the old one had not acknowledged come again, the learner drops what it had), so
    the episode the kill met is whole, every step once, and nothing is cut."""
    for wid in ("sim-0", "sim-1"):
        met = min(t.episode for t in new if t.worker == wid)  # the episode going on at the kill (or the next)
        wait_until(lambda wid=wid, met=met: (wid, met) in {(r["worker"], r["episode"]) for r in episodes(stack)},
                   60, f"the row of {wid}'s episode {met}", poll_s=0.5)
        rows = {(r["worker"], r["episode"]): r for r in episodes(stack)}
        steps = [t.step for t in transitions(stack) if t.worker == wid and t.episode == met]
        assert steps == list(range(len(steps))), (wid, met, steps[:5], len(steps))  # from 0, no gap, none twice
        assert rows[wid, met].get("extra", {}).get("end") != "gate_lost", rows[wid, met]
        assert rows[wid, met]["steps"] == len(steps)
    assert stack.watch.latest("learner-0").get("learner/episodes_cut", 0) == 0


def test_killed_learner_restarts_from_checkpoint_and_log(stack: Stack) -> None:
    w = stack.watch
    wait_until(lambda: (stack.run_dir / "checkpoints" / "last.pt").exists(), 30, "a first checkpoint")
    t_kill = time.time_ns()
    stack.procs["learner"].kill()
    logged = [m for m in decode_log(stack.run_dir / "transitions.log") if isinstance(m, Transition)]
    version_before = w.latest("gate-0")["weights/version"]
    t_restart = time.time_ns()
    stack.start("learner", "hiril.learner", stack.learner_args)

    def rebuilt() -> dict | None:
        ms = [m for m in w.history("learner-0") if m.t_ns > t_restart]
        return ms[0].values if ms else None
    first = wait_until(rebuilt, 60, "the restarted learner's metrics")
    assert first["replay/size"] >= len(logged)  # every delivered transition is back in replay
    assert first["learner/received"] >= len(logged)
    # The new learner publishes past every version the gate used, and the gate follows.
    wait_until(lambda: w.latest("gate-0")["weights/version"] > version_before, 60, "new weights at the gate")
    # What the gate finished while no learner was alive was held and reaches the new one.
    assert max(v.get("gate/held", 0) for m in w.history("gate-0") if m.t_ns > t_kill for v in [m.values]) > 0
    wait_until(lambda: w.latest("gate-0").get("gate/held", 1) == 0 and w.history("gate-0")[-1].t_ns > t_restart,
               30, "the gate to send every held transition")
    t_back = time.time_ns()
    # The rate limiter holds the workers until the new learner has made the updates its backlog owes
    # (the update-to-data ratio is kept across the restart), so new steps come after that catch-up.
    # The backlog is what the workers took while no learner was alive: local workers step ~1.75x as
    # fast as lockstep ones, and on a loaded machine the updates for it took over 120 s (CI, 12-23).
    wait_until(lambda: any(t.t_ns > t_back for t in transitions(stack)), 180, "transitions after the catch-up",
               poll_s=0.5)
    trs = [t for t in transitions(stack) if t.t_ns > t_kill - 2_000_000_000]
    held = [t for t in trs if t_kill < t.t_ns < t_restart + 2_000_000_000]
    assert len(held) >= 10, len(held)
    assert w.latest("gate-0").get("gate/held_dropped", 0) == 0
    # What the old learner had queued but not logged when it died comes again from the gate's
    # re-send window; the new learner drops what it had logged.
    assert w.latest("gate-0").get("gate/resent", 0) > 0
    wait_until(lambda: w.latest("learner-0").get("learner/duplicates", 0) > 0, 20,
               "the learner to drop re-sent duplicates")
    for wid in ("sim-0", "sim-1"):  # around the learner's restart each episode's steps run on: no gap, nothing twice
        by_ep: dict[int, list[int]] = {}
        for t in trs:
            if t.worker == wid:
                by_ep.setdefault(t.episode, []).append(t.step)
        missing = sum(max(steps) - min(steps) + 1 - len(set(steps)) for steps in by_ep.values())
        assert missing == 0, (wid, missing)
        for steps in by_ep.values():
            assert len(steps) == len(set(steps)) and steps == sorted(steps)


def test_services_exit_zero_on_sigterm(stack: Stack) -> None:
    for name in ["op-0", "op-1", "sim-0", "sim-1", "gate", "learner"]:
        p = stack.procs[name]
        if p.proc.poll() is not None:  # killed by a test above
            continue
        assert p.stop(timeout_s=20) == 0, name
    assert (stack.run_dir / "checkpoints" / "last.pt").exists()
