"""bench/scale.py --quick runs end to end with real processes (router, gate, two learners) and real Zenoh
sessions for its synthetic workers and gates, and ends with one JSON line whose figures say that every
synthetic worker was answered and every shipped transition was logged (behaviour; speed is the bench's)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from bench_cli import run_bench


@pytest.mark.slow
def test_scale_bench_quick_answers_every_worker_and_logs_every_transition(tmp_path: Path) -> None:
    out = tmp_path / "scale.json"
    last = run_bench("scale.py", "--quick", out=out, timeout=540)
    workers, gates = ["1", "4"], ["1", "2"]  # --quick's counts
    for key in ("gate_decisions_per_s", "gate_decide_p50_ms", "gate_decide_p99_ms", "gate_batch_rows_mean"):
        assert sorted(last[key]) == workers, key
    for key in ("learner_ingest_per_s", "learner_updates_per_s_ingesting", "learner_ingest_per_s_training"):
        assert sorted(last[key]) == gates, key

    assert set(last["gate"]) == {"unpaced", "50_per_s"}
    for rate, phases in last["gate"].items():
        for n, r in phases.items():
            what = f"gate {rate} {n} workers"
            assert r["workers_answered"] == int(n), what  # every synthetic worker got decisions...
            assert r["decisions_min_per_worker"] > 0, what  # ...within the measuring window too
            assert r["decisions_per_s"] > 0 and r["transitions_per_s"] > 0, what  # and its steps were shipped
            assert r["decide_p50_ms"] <= r["decide_p99_ms"], what
            assert r["batch_rows_mean"] >= 1.0 and r["gate_rejected_in_window"] == {}, what  # well-formed load
    assert max(r["batch_rows_mean"] for r in last["gate"]["unpaced"].values()) > 1.0  # 4 workers share calls
    assert last["gate_every_worker_decided"] is True

    assert last["learner_lost"] == 0
    for mode, phases in last["learner"].items():
        for g, r in phases.items():
            what = f"learner {mode} {g} gates"
            assert r["sent"] > 0 and r["episodes"] > 0, what  # the synthetic gates shipped, episodes ended
            assert r["lost"] == 0 and r["duplicates"] == 0 and r["rejected"] == 0, what  # all logged, once
    # Without training the learner only ingests; training, it makes updates while it ingests. (How many
    # transitions a training learner takes within a short window depends on its update speed: not asserted.)
    assert all(r["ingest_per_s"] > 0 and r["updates_per_s"] == 0 for r in last["learner"]["no_train"].values())
    assert all(r["updates_per_s"] > 0 for r in last["learner"]["train"].values())
    assert all(not math.isnan(v) for v in last["gate_decide_p99_ms"].values())
