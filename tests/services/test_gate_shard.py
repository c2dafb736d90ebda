"""Gates sharded by worker and station id (``hiril.gate --workers 'siteA-*' --stations 'siteA-*'``).

The pattern and its Zenoh key expression first (a real zenoh KeyExpr says what it matches),
then a real run on one router on 127.0.0.1: one learner, two gates (``gate-siteA`` serving
``siteA-*``, ``gate-siteB`` serving ``siteB-*``, each with its own --hold-dir), one sim worker
and one simulated expert station per site. Each worker is commanded by its own gate only, each
station is leased by its own gate only, each gate's Roster lists only its own, and the learner
logs both workers' steps, each shipped by its worker's gate; with the workers' a_RL and DU at
the gate and in each worker (``--inference gate | local``: a local worker follows the TauState
of its own shard's gate). Every wait is bounded.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from stack_helpers import TAU, Stack, Watcher, decode_log, free_port, wait_until

from hiril.gate.config import GateConfig
from hiril.router import start_router
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import Keys, ShardKeys, check_shard, in_shard, shard_chunk
from hiril.transport.messages import Roster, Transition
from hiril.transport.session import Node

RUN = "shard"
SITES = ("siteA", "siteB")
KEYS = Keys(RUN)


# -- the pattern -------------------------------------------------------------------------------
def test_a_prefix_shard_selects_its_workers_keys_and_no_others() -> None:
    shard = ShardKeys(KEYS, workers="siteA-*", stations="siteA-op-0")
    assert shard_chunk("siteA-*") == "siteA-$*" and shard_chunk("*") == "*" and shard_chunk("w-1") == "w-1"
    obs, steps = zenoh.KeyExpr(shard.obs), zenoh.KeyExpr(shard.steps)
    assert obs.intersects(zenoh.KeyExpr(KEYS.obs("siteA-sim-0")))
    assert obs.intersects(zenoh.KeyExpr(KEYS.obs("siteA-")))  # $* matches the empty rest too
    assert not obs.intersects(zenoh.KeyExpr(KEYS.obs("siteB-sim-0")))
    assert not obs.intersects(zenoh.KeyExpr(KEYS.obs("xsiteA-sim-0")))
    assert steps.intersects(zenoh.KeyExpr(KEYS.steps("siteA-sim-3")))
    assert not steps.intersects(zenoh.KeyExpr(KEYS.steps("siteB-sim-3")))
    stin = zenoh.KeyExpr(shard.station_input)
    assert stin.intersects(zenoh.KeyExpr(KEYS.station_input("siteA-op-0")))
    assert not stin.intersects(zenoh.KeyExpr(KEYS.station_input("siteA-op-1")))
    assert zenoh.KeyExpr(ShardKeys(KEYS).obs) == zenoh.KeyExpr(KEYS.obs_all)  # '*': what one gate subscribes
    assert shard.has_worker("siteA-sim-0") and not shard.has_worker("siteB-sim-0")
    assert shard.has_station("siteA-op-0") and not shard.has_station("siteA-op-1")
    assert in_shard("*", "anything")


@pytest.mark.parametrize("bad", ["site*A", "**", "siteA-$*", "site/A*", "", "site A*", "a" * 65])
def test_a_bad_shard_pattern_is_refused_with_what_to_use(bad: str) -> None:
    with pytest.raises(ValueError, match="is not a shard: use"):
        check_shard(bad, "--workers")
    with pytest.raises(ValueError, match="--workers"):
        GateConfig(zenoh="tcp/127.0.0.1:7447", workers=bad)
    with pytest.raises(ValueError, match="--stations"):
        GateConfig(zenoh="tcp/127.0.0.1:7447", stations=bad)


# -- a sharded run -----------------------------------------------------------------------------
class ShardedStack(Stack):
    """router + learner (--no-train) + per site: a gate (--workers/--stations SITE-*), a sim worker
    SITE-sim-0 and an expert station SITE-op-0; plus a test client watching commands and rosters."""

    def __init__(self, run_dir: Path, inference: str) -> None:  # Stack's helpers (start, log_tails, close)
        self.time_limit_s, self.inference, self.mode = 6.0, inference, "client"
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.run_dir = run_dir
        self.router = start_router(self.endpoint, timeout_s=30)
        self.procs = {}
        self.common = ["--zenoh", self.endpoint, "--run", RUN, "--metrics-every-s", "0.2", "--log-level", "WARNING"]
        try:
            self.start("learner", "hiril.learner", ["--run-dir", str(run_dir), "--no-train", "--eval-every", "0",
                                                    "--checkpoint-every-s", "30"])
            for site in SITES:
                self.start(f"gate-{site}", "hiril.gate", [
                    "--gate-id", f"gate-{site}", "--workers", f"{site}-*", "--stations", f"{site}-*",
                    "--hold-dir", str(run_dir.parent / f"hold-{site}"),
                    "--threshold", "fixed", "--tau-risk", str(TAU), "--max-wait-s", "0.3"])
            for j, site in enumerate(SITES):
                self.start(f"{site}-op-0", "hiril.operator", ["--station-id", f"{site}-op-0", "--model", "expert",
                                                              "--seed", str(j)])
            self.node = Node.connect(self.endpoint, KEYS, "station", "watcher")
            self.watch = Watcher(self.node)
            self.rosters = self.node.subscribe(KEYS.roster, capacity=4096)
            for site in SITES:
                self.start_sim(f"{site}-sim-0")
        except BaseException:
            for p in self.procs.values():
                p.stop()
            self.router.stop()
            raise


@pytest.fixture(scope="module", params=["gate", "local"])  # the workers' --inference: each gate serves either
def sharded(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ShardedStack]:
    with ShardedStack(tmp_path_factory.mktemp("shard") / "run", request.param) as s:
        yield s


def logged(stack: ShardedStack) -> list[Transition]:
    path = stack.run_dir / "transitions.log"
    return [m for m in decode_log(path) if isinstance(m, Transition)] if path.exists() else []


def per_worker(stack: ShardedStack) -> dict[str, list[Transition]]:
    out: dict[str, list[Transition]] = {}
    for t in logged(stack):
        out.setdefault(t.worker, []).append(t)
    return out


@pytest.mark.slow  # ~90 s with the set-up on a loaded 2-core machine (7 processes)
@pytest.mark.timeout(300)
def test_each_gate_serves_its_own_site_and_the_learner_logs_both(sharded: ShardedStack) -> None:
    workers = [f"{site}-sim-0" for site in SITES]
    try:
        wait_until(lambda: all(len(per_worker(sharded).get(w, [])) >= 40 for w in workers), 120,
                   "40 logged steps of each site's worker", poll_s=0.5)
    except AssertionError as exc:
        raise AssertionError(f"{exc}: logged {dict((w, len(v)) for w, v in per_worker(sharded).items())}") from None
    # Each worker's commands came from its own gate only (both gates are alive and see every key;
    # a local worker gets commands for its takeover requests only, and follows its own gate's TauState).
    cmds = sharded.watch.commands()
    senders = {w: {c.sender for _, cw, c in cmds if cw == w} for w in workers}
    assert senders == {f"{site}-sim-0": {f"gate-{site}"} for site in SITES}, senders
    # The learner got both sites' steps, each shipped by its worker's gate, with no step twice.
    by_worker = per_worker(sharded)
    for site in SITES:
        trs = by_worker[f"{site}-sim-0"]
        assert {t.sender for t in trs} == {f"gate-{site}"}
        keys = [(t.episode, t.step) for t in trs]
        assert len(keys) == len(set(keys))
        # A human step of a site's worker was driven by that site's station.
        assert {t.station for t in trs if t.source == "human"} <= {f"{site}-op-0"}
    human = {w: sum(t.source == "human" for t in v) for w, v in by_worker.items()}
    assert all(n > 0 for n in human.values()), f"no takeover by a station on some worker: {human}"


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_each_gates_roster_lists_only_its_own_workers_and_stations(sharded: ShardedStack) -> None:
    dec, seen = Decoder(Roster), {}

    def both_full() -> bool:
        for item in sharded.rosters.drain():
            r = dec.decode(item.payload)
            if not isinstance(r, Rejected):
                seen.setdefault(r.sender, []).append(r)
        return all(any(r.workers and r.stations for r in seen.get(f"gate-{site}", [])) for site in SITES)

    wait_until(both_full, 60, "a roster with workers and stations from each gate", poll_s=0.2)
    for site in SITES:
        rosters = seen[f"gate-{site}"]
        workers = {w for r in rosters for w in r.workers}
        stations = {s.station for r in rosters for s in r.stations}
        assert workers == {f"{site}-sim-0"}, (site, workers)
        assert stations == {f"{site}-op-0"}, (site, stations)
