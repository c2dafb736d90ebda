"""bench/transport_rtt.py runs end to end on a tiny budget and ends with one JSON line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_transport_rtt_bench_cli_prints_measured_numbers(tmp_path: Path) -> None:
    out = tmp_path / "rtt.json"
    proc = subprocess.run(
        [sys.executable, "bench/transport_rtt.py", "--scene", "synthetic", "--rounds", "40", "--warmup", "5",
         "--blocks", "2", "--handoffs", "5", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=180,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    last = json.loads(proc.stdout.strip().splitlines()[-1])
    assert last == json.loads(out.read_text())
    assert last["rounds"] == 40
    for key in ("rtt_p50_ms", "rtt_p99_ms", "raw_rtt_p99_ms", "full_scene_rtt_p99_ms", "handoff_p99_ms"):
        assert last[key] > 0, key
    assert last["rtt_p50_ms"] <= last["rtt_p99_ms"]
    assert last["full_scene_payload_bytes"] > last["payload_bytes"] > 0
