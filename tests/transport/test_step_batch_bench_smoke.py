"""bench/step_batch.py runs end to end on a tiny budget (real router, gates, local sims) and ends
with one JSON line comparing a message per step with batched steps: the batched workers really
sent several steps a message, the single ones one."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_cli import assert_cores_add_up, run_bench


@pytest.mark.slow
def test_step_batch_bench_compares_one_message_per_step_with_batches(tmp_path: Path) -> None:
    out = tmp_path / "step_batch.json"
    last = run_bench("step_batch.py", "--rounds", "1", "--seconds", "1.5", "--warmup", "0.5", out=out, timeout=280)
    for n in ("single", "batched"):
        assert last[f"{n}_1w_steps_per_s"] > 0 and last[f"{n}_2w_steps_per_s"] > 0
        cores = last[f"{n}_cores_busy_1w"]
        assert_cores_add_up(cores)
        assert last[f"{n}_gate_cpu_us_per_step"] > 0 and 0 < last[f"{n}_two_worker_ceiling"] <= 2
    assert last["single_steps_per_message"] == 1.0
    assert last["batched_steps_per_message"] > 1.5  # batches of several steps went out
    assert last["batched_vs_single_1w"] > 0 and last["gate_cpu_batched_vs_single"] > 0
