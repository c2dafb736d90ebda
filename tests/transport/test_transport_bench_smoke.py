"""bench/transport.py runs end to end on a tiny budget (real router, gates, learners, sims,
a station) and ends with one JSON line holding the issue's figures for both wait settings and for
local inference (hiril.sim --inference local)."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_cli import assert_cores_add_up, run_bench


@pytest.mark.slow
def test_transport_bench_measures_both_wait_settings(tmp_path: Path) -> None:
    out = tmp_path / "transport.json"
    last = run_bench("transport.py", "--rounds", "1", "--seconds", "1.5", "--warmup", "1", "--spin-us", "1500",
                     out=out, timeout=280)
    assert last["spin_us"] == 1500 and last["rounds"] == 1
    for sfx in ("", "_spin"):  # every phase moved steps and answered them
        for key in ("step_rtt_p50_ms", "step_rtt_p99_ms", "distributed_1w_steps_per_s",
                    "distributed_1w_learner_off_steps_per_s", "distributed_2w_learner_off_steps_per_s",
                    "distributed_vs_embedded", "two_worker_scaling"):
            assert last[key + sfx] > 0, key + sfx
        assert last["step_rtt_p50_ms" + sfx] <= last["step_rtt_p99_ms" + sfx]
        assert last["rows_per_gate_batch_2w" + sfx] >= 1.0
    assert last["embedded_steps_per_s"] > 0 and last["handoff_samples"] > 0
    for key in ("local_distributed_vs_embedded", "local_two_worker_scaling", "local_distributed_1w_steps_per_s",
                "local_distributed_2w_learner_off_steps_per_s"):  # local inference moved steps too
        assert last[key] > 0, key
    assert last["local_handoff_samples"] > 0 and last["local_handoff_p50_ms"] <= last["local_handoff_p99_ms"]
    for n in (1, 2):  # the cores each part kept busy, and the ceiling they put on two-worker scaling
        cores = last[f"local_cores_busy_{n}w"]
        assert_cores_add_up(cores)
    assert 0 < last["local_two_worker_ceiling"] <= 2 and 0 < last["two_worker_ceiling"] <= 2
