"""A gate and a worker killed together: the worker's episode numbers go on, no step is lost.

A restarted worker starts counting at episode 0; a gate that lived through it tells it the
next number. When both die at once (a host reboot, ``docker compose restart gate sim``), the new
gate knows the number only if the old one kept it: with ``--hold-dir`` the gate keeps each
worker's next episode in ``DIR/episodes-<run>.json``. Without that the new episodes reuse
numbers the learner has logged, and the learner drops their steps as re-sent copies. The
workers' ledgers (``--ledger``) and ``python -m hiril.experiments.ledger`` check the outcome."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from stack_helpers import TAU, free_port, wait_until
from test_ledger import LedgerStack, transitions

from hiril.sim.ledger import read_ledger

pytestmark = pytest.mark.timeout(300)


class HoldDirStack(LedgerStack):
    """LedgerStack whose gate has a --hold-dir and whose workers a --spool-dir (as hiril.up's and compose's)."""

    def start(self, name: str, module: str, args: list[str]):  # noqa: ANN201 - procs.ServiceProcess
        if name == "gate":
            args = [*args, "--hold-dir", str(self.run_dir.parent / "gate")]
        elif module == "hiril.sim":
            args = [*args, "--spool-dir", str(self.run_dir.parent / "sims")]
        return super().start(name, module, args)


# gate placement in the slow set: local (the default) keeps the default run under its 20 minutes
@pytest.mark.parametrize("inference", [pytest.param("gate", marks=pytest.mark.slow), "local"])
def test_gate_and_worker_killed_together_keep_the_episode_count_and_lose_nothing(tmp_path: Path,
                                                                                   inference: str) -> None:
    """In both placements of a_RL and DU: a local worker runs ahead of the gate's acknowledgement
    (up to a TauState period of steps), so what the gate had not taken when both died comes from
    the worker's spool, sent by its next process before its first step."""
    faults: list[dict] = []
    with HoldDirStack(tmp_path / "run", tmp_path, sims=1, stations=1, time_limit_s=3.0,
                      learner_args=("--utd-slack", "None"), inference=inference) as stack:
        run_dir = stack.run_dir
        wait_until(lambda: len({t.episode for t in transitions(run_dir)}) >= 3, 90,
                   "three episodes of sim-0 at the learner", poll_s=0.5)
        before = max(t.episode for t in transitions(run_dir))
        stack.procs["gate"].kill()
        stack.procs["sim-0"].kill()
        t_kill = time.time()
        faults += [{"t": t_kill, "service": s, "kind": "kill"} for s in ("gate", "sim-0")]
        stack.start("gate", "hiril.gate", ["--threshold", "fixed", "--tau-risk", str(TAU), "--max-wait-s", "0.3"])
        stack.start_sim("sim-0")
        wait_until(lambda: sum(1 for t in transitions(run_dir) if t.t_ns > t_kill * 1e9) >= 30, 90,
                   "sim-0's steps through the new gate", poll_s=0.5)
        late = [t for t in transitions(run_dir) if t.t_ns > t_kill * 1e9]
        # The worker's spool may hand over the rest of an episode begun before the kill (those steps
        # reach the learner after it); every episode begun after the restart must take a new number.
        after = sorted({t.episode for t in late if t.step == 0})
        assert after and after[0] > before, (f"episode numbers reused after the restart: {after[:5]} after {before} "
                                             f"(late steps: {sorted({(t.episode, t.step) for t in late})[:8]})")
        kept = json.loads((tmp_path / "gate" / "episodes-svc.json").read_text())
        assert kept["sim-0"] >= after[0]
        faults.append({"t": time.time(), "service": "sim-0", "kind": "stop"})
        assert stack.procs["sim-0"].stop() == 0
        time.sleep(2.0)  # the gate's abort and the last steps reach the learner
        for name in ("op-0", "gate", "learner"):
            assert stack.procs[name].stop(timeout_s=30) == 0, name
    assert_nothing_lost(tmp_path, run_dir, faults)


class SpoolOnlyStack(LedgerStack):
    """LedgerStack whose workers have a --spool-dir and whose gate keeps no --hold-dir."""

    def start(self, name: str, module: str, args: list[str]):  # noqa: ANN201 - procs.ServiceProcess
        if module == "hiril.sim":
            args = [*args, "--spool-dir", str(self.run_dir.parent / "sims")]
        return super().start(name, module, args)


def test_a_local_worker_restarted_with_a_gate_that_kept_no_numbers_goes_on_from_its_spool(tmp_path: Path) -> None:
    """The new gate knows nothing of the worker, so the recovered steps make it take their episode
    on; the worker's next process then announces episode 0 (where every process starts), which
    ends that episode as a lost worker's, and the gate moves the worker past it: no number reused,
    nothing lost, and the worker does not wait for ever on a gate that ignores its announcement."""
    # 30 s episodes (300 steps): the kill lands inside one, with its end not yet taken.
    # No takeovers (tau far above any DU): the worker never waits on the gate, so when it is killed
    # its spool holds the steps of the last TauState period.
    with SpoolOnlyStack(tmp_path / "run", tmp_path, sims=1, stations=1, time_limit_s=30.0, tau=1e6,
                        learner_args=("--utd-slack", "None"), inference="local") as stack:
        run_dir = stack.run_dir
        killed_at, faults = kill_inside_an_episode_and_go_on(stack, tmp_path, ("gate", "sim-0"))
    killed_in = killed_at["e"]
    rows = {r["episode"]: r for r in map(json.loads, (run_dir / "episodes.jsonl").read_text().splitlines())}
    # Ended as a lost worker's when the new process announced itself; by the env if it had ended it.
    assert rows[killed_in]["extra"].get("end") == (None if "end" in killed_at else "worker_lost"), rows[killed_in]
    assert min(e for e in rows if e > killed_in) == killed_in + 1  # and the worker went on past it
    assert_nothing_lost(tmp_path, run_dir, faults)


def test_a_local_worker_driving_alone_keeps_its_episode_through_a_gate_restart_with_hold_dir(tmp_path: Path) -> None:
    """hiril.up's and compose's set-up (local inference, --hold-dir, --spool-dir), the gate alone
    SIGKILLed while the policy drives (no takeovers: nothing but the worker's Transitions and its
    notice tell the new gate where it is). The new gate's kept numbers say the worker's episode may
    still run; it takes that episode on, whole, and the worker goes on past it: nothing lost, none
    twice, no episode cut."""
    with HoldDirStack(tmp_path / "run", tmp_path, sims=1, stations=1, time_limit_s=30.0, tau=1e6,
                      learner_args=("--utd-slack", "None"), inference="local") as stack:
        run_dir = stack.run_dir
        killed_at, faults = kill_inside_an_episode_and_go_on(stack, tmp_path, ("gate",))
    killed_in = killed_at["e"]
    rows = {r["episode"]: r for r in map(json.loads, (run_dir / "episodes.jsonl").read_text().splitlines())}
    steps = [t.step for t in transitions(run_dir) if t.episode == killed_in]
    assert steps == list(range(len(steps))), (steps[:5], len(steps))  # from 0, no gap, none twice
    assert rows[killed_in]["steps"] == len(steps)
    assert rows[killed_in]["extra"].get("end") is None, rows[killed_in]  # ended by the env, not cut or aborted
    assert min(e for e in rows if e > killed_in) == killed_in + 1
    assert_nothing_lost(tmp_path, run_dir, faults)


def kill_inside_an_episode_and_go_on(stack: LedgerStack, tmp_path: Path, kill: tuple[str, ...]) -> tuple[dict, list]:
    """SIGKILL ``kill`` (the gate, and sim-0 if named) while sim-0 is 20-100 steps into an episode
    (tau 1e6: the policy drives), start them again, wait for 30 steps of its next episode and stop
    everything: (sim-0's last ledger step before the kill, the faults for assert_nothing_lost)."""
    run_dir = stack.run_dir
    def inside(rec: dict) -> bool:  # 20-100 steps in, not its last step
        return 20 <= rec["s"] <= 100 and "end" not in rec

    wait_until(lambda: len(transitions(run_dir)) >= 50 and inside(last_step(tmp_path)), 120,
               "sim-0 inside an episode, its steps at the learner", poll_s=0.1)
    for name in kill:
        stack.procs[name].kill()
    t_kill = time.time()
    faults = [{"t": t_kill, "service": name, "kind": "kill"} for name in kill]
    killed_at = last_step(tmp_path)
    stack.start("gate", "hiril.gate", ["--threshold", "fixed", "--tau-risk", "1e6", "--max-wait-s", "0.3"])
    if "sim-0" in kill:
        stack.start_sim("sim-0")
    wait_until(lambda: sum(1 for t in transitions(run_dir) if t.episode > killed_at["e"]) >= 30, 90,
               "sim-0's next episode through the new gate", poll_s=0.5)
    faults.append({"t": time.time(), "service": "sim-0", "kind": "stop"})
    assert stack.procs["sim-0"].stop() == 0
    time.sleep(2.0)
    for name in ("op-0", "gate", "learner"):
        assert stack.procs[name].stop(timeout_s=30) == 0, name
    return killed_at, faults


def last_step(tmp_path: Path) -> dict:
    """sim-0's last step record in its ledger ({"e", "s", ...}; {"e": -1, "s": -1} before any)."""
    steps = [r for r in read_ledger(tmp_path / "sim-0.ledger") if r["k"] == "step"] if (
        tmp_path / "sim-0.ledger").exists() else []
    return steps[-1] if steps else {"e": -1, "s": -1}


def assert_nothing_lost(tmp_path: Path, run_dir: Path, faults: list[dict]) -> None:
    """hiril.experiments.ledger on sim-0's ledger and the faults: nothing lost or duplicated."""
    (tmp_path / "faults.jsonl").write_text("".join(json.dumps(f) + "\n" for f in faults))
    out = subprocess.run([sys.executable, "-m", "hiril.experiments.ledger", str(run_dir),
                          "--ledgers", str(tmp_path / "sim-0.ledger"), "--faults", str(tmp_path / "faults.jsonl")],
                         capture_output=True, text=True, timeout=120)
    print(out.stdout)
    rep = json.loads(out.stdout.strip().splitlines()[-1])
    assert rep["lost"] == 0 and rep["duplicated"] == 0, out.stdout
    assert out.returncode == 0, out.stdout + out.stderr


def test_kept_numbers_round_trip_and_a_bad_file_says_what_to_do(tmp_path: Path) -> None:
    from hiril.gate.service import load_next_episodes, save_next_episodes

    path = tmp_path / "gate" / "episodes-run.json"
    assert load_next_episodes(path) == {} and load_next_episodes(None) == {}
    save_next_episodes(path, {"sim-0": 7, "sim-1": 0})
    assert load_next_episodes(path) == {"sim-0": 7, "sim-1": 0}
    assert not path.with_name(path.name + ".tmp").exists()
    for bad in ("{", '{"sim-0": -1}', '["sim-0"]', '{"sim-0": 1.5}'):
        path.write_text(bad)
        with pytest.raises(ValueError, match="fix or delete it"):
            load_next_episodes(path)


@pytest.mark.parametrize("local", [True, False], ids=["local", "gate"])
def test_a_new_gate_lets_a_worker_run_the_episode_its_predecessor_had_just_handed_it(tmp_path: Path,
                                                                                    local: bool) -> None:
    """The race a gate kill can meet: the old gate reset the worker to episode 10 (keeping 11 in
    --hold-dir) and died before the worker's first step of it. The new gate, meeting the worker's
    step-0 notice of 10, lets it run 10 (no reset, no skipped number). A step-0 notice of a lower
    number, or of episode 0 (what a new process of the worker announces, after its previous one may
    have sent steps of 0), is reset to the kept number."""
    from hiril.gate.config import GateConfig
    from hiril.gate.service import GateService, load_next_episodes, save_next_episodes
    from hiril.router import start_router
    from hiril.transport.messages import StepObs, obs_to_bytes
    from hiril.transport.service import connect

    kept = tmp_path / "episodes-default.json"
    save_next_episodes(kept, {"sim-0": 11, "sim-1": 11, "sim-2": 1})
    data, shape = obs_to_bytes(np.zeros(66, np.float32))

    def notice(worker: str, episode: int) -> StepObs:
        return StepObs(sender=worker, episode=episode, step=0, obs=data, obs_shape=shape, local=local,
                       scene={"t": 0.0, "road": {"lanes": 3}})

    router = start_router(f"tcp/127.0.0.1:{free_port()}", timeout_s=30.0)
    try:
        cfg = GateConfig(zenoh=router.endpoint, hold_dir=tmp_path)
        with connect(cfg, "gate", "gate-0") as node:
            service = GateService(cfg, node)
            try:
                for worker, episode in (("sim-0", 10), ("sim-1", 9), ("sim-2", 0)):
                    service._on_obs(notice(worker, episode), time.monotonic())
                books = service.books
                assert books["sim-0"].episode == 10 and books["sim-0"].state == ("local" if local else "decide")
                assert (books["sim-1"].episode, books["sim-1"].state) == (11, "resetting")
                assert (books["sim-2"].episode, books["sim-2"].state) == (1, "resetting")
                assert load_next_episodes(kept) == {"sim-0": 11, "sim-1": 12, "sim-2": 2}
            finally:
                service.close()
    finally:
        router.stop()
