"""bench/transport_rtt.py runs end to end on a tiny budget and ends with one JSON line."""

from __future__ import annotations

from pathlib import Path

from bench_cli import run_bench


def test_transport_rtt_bench_cli_prints_measured_numbers(tmp_path: Path) -> None:
    out = tmp_path / "rtt.json"
    last = run_bench("transport_rtt.py", "--scene", "synthetic", "--rounds", "40", "--warmup", "5", "--blocks", "2",
                     "--handoffs", "5", out=out, timeout=180)
    assert last["rounds"] == 40
    for key in ("rtt_p50_ms", "rtt_p99_ms", "raw_rtt_p99_ms", "full_scene_rtt_p99_ms", "handoff_p99_ms"):
        assert last[key] > 0, key
    assert last["rtt_p50_ms"] <= last["rtt_p99_ms"]
    assert last["full_scene_payload_bytes"] > last["payload_bytes"] > 0
