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

import pytest
from stack_helpers import TAU, wait_until
from test_ledger import LedgerStack, transitions

pytestmark = pytest.mark.timeout(300)


class HoldDirStack(LedgerStack):
    """LedgerStack whose gate has a --hold-dir (as hiril.up's and compose's)."""

    def start(self, name: str, module: str, args: list[str]):  # noqa: ANN201 - procs.ServiceProcess
        if name == "gate":
            args = [*args, "--hold-dir", str(self.run_dir.parent / "gate")]
        return super().start(name, module, args)


def test_gate_and_worker_killed_together_keep_the_episode_count_and_lose_nothing(tmp_path: Path) -> None:
    faults: list[dict] = []
    with HoldDirStack(tmp_path / "run", tmp_path, sims=1, stations=1, time_limit_s=3.0,
                      learner_args=("--utd-slack", "None")) as stack:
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
        after = sorted({t.episode for t in transitions(run_dir) if t.t_ns > t_kill * 1e9})
        assert after[0] > before, f"episode numbers reused after the restart: {after[:5]} after {before}"
        kept = json.loads((tmp_path / "gate" / "episodes-svc.json").read_text())
        assert kept["sim-0"] >= after[0]
        faults.append({"t": time.time(), "service": "sim-0", "kind": "stop"})
        assert stack.procs["sim-0"].stop() == 0
        time.sleep(2.0)  # the gate's abort and the last steps reach the learner
        for name in ("op-0", "gate", "learner"):
            assert stack.procs[name].stop(timeout_s=30) == 0, name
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
