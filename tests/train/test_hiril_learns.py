"""HiRIL with the expert operator on S0 learns to drive: its greedy policy clearly beats a random one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EPISODES = 5  # evaluation episodes, seeds 10000.. for the policy and 0.. for random (same traffic law)


def _run(args: list[str], timeout: float) -> None:
    out = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_hiril_with_expert_beats_random_policy_on_s0(tmp_path: Path) -> None:
    run = tmp_path / "hiril"
    # ~30 episodes: with the budget threshold the expert drives ~76% of these steps; the greedy
    # policy was still crashing after 3,000 steps and drove S0 cleanly after 4,500 (seed 0).
    _run(["-m", "hiril.train", "--algo", "hiril", "--scenario", "0", "--seed", "0", "--episodes", "40",
          "--max-steps", "4500", "--tau-risk", "0.05", "--eval-every", "0", "--run-dir", str(run), "--no-progress"],
         timeout=900)
    _run(["-m", "hiril.evaluate", "--run", str(run), "--scenarios", "0", "--episodes", str(EPISODES),
          "--no-progress"], timeout=300)
    policy = json.loads((run / "eval.json").read_text())["scenarios"]["0"]
    _run([str(ROOT / "bench" / "operators.py"), "--models", "random", "--scenarios", "s0",
          "--episodes", str(EPISODES), "--out", str(tmp_path)], timeout=300)
    rand = json.loads((tmp_path / "operators.json").read_text())[0]
    train = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    assert any(e["human_steps"] > 0 for e in train), "the gate must have handed over to the expert"
    # Random drives ~15 m before it crashes or leaves the road; the learned policy must go much further.
    assert policy["mean_distance_m"] > rand["mean_distance_m"] + 15.0, (policy, rand)
    assert policy["mean_reward"] > rand["mean_return"] + 30.0, (policy, rand)
