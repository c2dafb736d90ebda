"""Same seed => identical training for the first 1,000 steps (episodes, stats and weights),
with or without the periodic greedy evaluation in between (it must not perturb training)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch


def _train(run: Path, seed: int, eval_every: int = 0) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "hiril.train", "--algo", "hiril", "--seed", str(seed), "--episodes", "100",
         "--max-steps", "1000", "--learning-starts", "128", "--run-dir", str(run), "--no-progress",
         "--tau-risk", "0.05", "--threads", "1", "--eval-every", str(eval_every), "--eval-episodes", "1"],
        capture_output=True, text=True, timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]


def _digest(run: Path) -> tuple[str, str, str]:
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=False)["agent"]
    h = hashlib.sha256()
    for part in ("actor", "critic"):
        for k, v in sorted(state[part].items()):
            h.update(k.encode())
            h.update(v.numpy().tobytes())
    eps = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    stats = (run / "train_stats.jsonl").read_text()
    return h.hexdigest(), json.dumps(eps, sort_keys=True), stats


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_same_seed_gives_identical_first_1000_steps(tmp_path: Path) -> None:
    _train(tmp_path / "a", seed=3)
    _train(tmp_path / "b", seed=3, eval_every=2)
    _train(tmp_path / "c", seed=4)
    a, b, c = _digest(tmp_path / "a"), _digest(tmp_path / "b"), _digest(tmp_path / "c")
    eps = [json.loads(x) for x in (tmp_path / "a" / "episodes.jsonl").read_text().splitlines()]
    assert sum(e["steps"] for e in eps) == 1000
    assert len((tmp_path / "b" / "eval.jsonl").read_text().splitlines()) >= 2
    assert a == b, "same seed, and greedy evaluations in between, must give identical training"
    assert a[0] != c[0], "a different seed must give different weights"
