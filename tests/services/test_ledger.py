"""Nothing lost across a learner kill and a gate kill, proved with the workers' ledgers (issue 18 part 1).

A real stack on 127.0.0.1 (router, learner, gate, two sim workers each with ``--ledger``, one
expert station). The learner, then the gate, is SIGKILLed mid-run and restarted; then the workers are stopped (the
gate aborts their open episodes), the gate and the learner. ``python -m hiril.experiments.ledger``
with the run's faults must find every step the workers took in the learner's log exactly once,
or in an episode the learner ended truncated for a fault that happened."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from stack_helpers import TAU, Stack, decode_log, wait_until

from hiril.transport.messages import Transition

pytestmark = pytest.mark.timeout(300)
SIMS = ("sim-0", "sim-1")


class LedgerStack(Stack):
    """stack_helpers.Stack whose workers keep a ledger each, in ``ledgers``."""

    def __init__(self, run_dir: Path, ledgers: Path, **kw: object) -> None:
        self.ledgers = ledgers
        super().__init__(run_dir, **kw)  # type: ignore[arg-type]

    def start_sim(self, wid: str):  # noqa: ANN201 - procs.ServiceProcess
        return self.start(wid, "hiril.sim", ["--worker-id", wid, "--scenario", "0", "--seed", wid[-1],
                                             "--time-limit-s", str(self.time_limit_s),
                                             "--ledger", str(self.ledgers / f"{wid}.ledger"),
                                             *self.inference_args()])


def transitions(run_dir: Path) -> list[Transition]:
    return [m for m in decode_log(run_dir / "transitions.log") if isinstance(m, Transition)]


# gate placement in the slow set: local (the default) keeps the default run under its 20 minutes
@pytest.mark.parametrize("inference", [pytest.param("gate", marks=pytest.mark.slow), "local"])
def test_a_killed_learner_and_gate_lose_no_step_the_workers_took(tmp_path: Path, inference: str) -> None:
    """In both placements of a_RL and DU (hiril.sim --inference): a local worker's Transitions go
    through the gate too, so the same hold / re-send / spool rules keep them."""
    faults: list[dict] = []
    # --utd-slack None: the restarted learner does not hold the workers while it redoes the updates
    # since its checkpoint (the steps go on at once; the ratio is not what this test is about).
    with LedgerStack(tmp_path / "run", tmp_path, sims=2, stations=1, learner_args=("--utd-slack", "None"),
                     inference=inference) as stack:
        run_dir, w = stack.run_dir, stack.watch
        wait_until(lambda: all(w.latest("learner-0").get(f"learner/from/{x}/rl", 0) >= 30 for x in SIMS),
                   90, "both workers' transitions at the learner")
        # The learner first: what it had queued unlogged comes again from the gate's re-send, and the
        # new learner must drop what it logged already.
        wait_until(lambda: (run_dir / "checkpoints" / "last.pt").exists(), 60, "a first checkpoint")
        stack.procs["learner"].kill()
        faults.append({"t": time.time(), "service": "learner", "kind": "kill"})
        stack.start("learner", "hiril.learner", stack.learner_args)
        t_back = time.time()
        wait_until(lambda: all(sum(1 for t in transitions(run_dir) if t.worker == x and t.t_ns > t_back * 1e9) >= 10
                               for x in SIMS), 90, "both workers' steps after the learner's restart", poll_s=0.5)
        assert w.latest("gate-0").get("gate/resent", 0) > 0
        stack.procs["gate"].kill()
        t_kill = time.time()
        faults.append({"t": t_kill, "service": "gate", "kind": "kill"})
        stack.start("gate", "hiril.gate", ["--threshold", "fixed", "--tau-risk", str(TAU), "--max-wait-s", "0.3"])
        wait_until(lambda: all(sum(1 for t in transitions(run_dir) if t.worker == x and t.t_ns > t_kill * 1e9) >= 10
                               for x in SIMS), 90, "both workers' steps through the new gate", poll_s=0.5)
        for name in ("op-0", *SIMS):  # the workers first: the gate ends their open episodes (worker_lost)
            faults.append({"t": time.time(), "service": name, "kind": "stop"})
            assert stack.procs[name].stop() == 0, name
        t_stop, seen = time.time_ns(), {"size": -1, "since": time.monotonic()}

        def settled() -> bool:  # the learner has logged all the gate sent: nothing held, the log still for 2 s
            size = (run_dir / "transitions.log").stat().st_size
            if size != seen["size"]:
                seen.update(size=size, since=time.monotonic())
            gate = w.history("gate-0")
            return (time.monotonic() - seen["since"] > 2.0 and bool(gate) and gate[-1].t_ns > t_stop
                    and gate[-1].values.get("gate/held", 1) == 0)
        wait_until(settled, 60, "the learner to log what the gate sent", poll_s=0.2)
        for name in ("gate", "learner"):
            assert stack.procs[name].stop(timeout_s=30) == 0, name
    (tmp_path / "faults.jsonl").write_text("".join(json.dumps(f) + "\n" for f in faults))
    out = subprocess.run([sys.executable, "-m", "hiril.experiments.ledger", str(run_dir),
                          "--ledgers", *(str(tmp_path / f"{w}.ledger") for w in SIMS),
                          "--faults", str(tmp_path / "faults.jsonl")], capture_output=True, text=True, timeout=120)
    print(out.stdout)
    assert out.returncode == 0, out.stdout + out.stderr
    rep = json.loads(out.stdout.strip().splitlines()[-1])
    logged = len(transitions(run_dir))
    assert rep["lost"] == 0 and rep["duplicated"] == 0 and rep["not_in_ledger"] == 0 and rep["faults_checked"]
    assert rep["delivered"] == logged >= 120
    assert rep["workers"] == list(SIMS)
    if inference == "gate":  # the kill met the workers mid-episode: the new gate reset them (the ledger says so)
        assert rep["episodes"].get("reset", 0) >= 1, rep["episodes"]
    else:  # a worker that infers locally keeps its episode: the new gate takes it on, nothing is cut
        rows = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines() if x.strip()]
        assert not [r for r in rows if r.get("extra", {}).get("end") == "gate_lost"], rows
