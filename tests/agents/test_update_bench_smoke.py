"""bench/update.py runs end to end on a tiny budget and ends with one JSON line: both agents'
update times, their parts, and the matmul FLOPs that bound them from below."""

from __future__ import annotations

from pathlib import Path

from bench_cli import run_bench


def test_update_bench_times_both_agents_and_their_flop_floor(tmp_path: Path) -> None:
    out = tmp_path / "update.json"
    last = run_bench("update.py", "--threads", "1", "--blocks", "1", "--steps-per-block", "4", out=out, timeout=240)
    assert last["matmul_gflops"] > 0
    for name in ("hiril", "td3"):
        assert last[f"{name}_update_cpu_ms"] > 0 and last[f"{name}_mflop_per_update"] > 0
        parts = last[f"{name}_parts_cpu_ms"]
        for key in ("sample", "critic_forward", "critic_backward", "critic_adam", "priorities", "actor"):
            assert parts[key] > 0, (name, key)
        # the floor is the FLOPs at the matmul rate, and the achieved rate the FLOPs over the CPU time
        floor = last[f"{name}_mflop_per_update"] / last["matmul_gflops"]
        assert abs(last[f"{name}_flop_floor_ms"] - floor) <= 0.002 + 0.01 * floor
        achieved = last[f"{name}_mflop_per_update"] / last[f"{name}_update_cpu_ms"]
        assert abs(last[f"{name}_achieved_gflops"] - achieved) <= 0.06 + 0.01 * achieved
    # a critic update multiplies batch 128 through widths (256, 128, 64) forward and backward: tens of MFLOP
    assert 10 < last["td3_mflop_per_update"] < 1000
