"""The gate keeps its takeover threshold's state in --hold-dir (hiril.gate.intervention.load_threshold):
a restarted gate goes on with the tau and the budget's schedule where the last one was, as an
embedded run resumed from its checkpoint does; without the file it starts from --tau-risk."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from stack_helpers import free_port


def _gate(tmp_path: Path, router_endpoint: str):
    from hiril.gate.config import GateConfig

    return GateConfig(zenoh=router_endpoint, hold_dir=tmp_path)  # the default budget rule, from tau 0.1


def test_a_restarted_gate_goes_on_with_the_threshold_the_last_one_kept_and_a_bad_file_is_refused(
        tmp_path: Path) -> None:
    from hiril.gate.intervention import load_threshold
    from hiril.gate.service import GateService
    from hiril.router import start_router
    from hiril.transport.messages import StepObs, obs_to_bytes
    from hiril.transport.service import connect

    data, shape = obs_to_bytes(np.zeros(66, np.float32))
    notice = StepObs(sender="sim-0", episode=0, step=0, obs=data, obs_shape=shape, local=False,
                     scene={"t": 0.0, "road": {"lanes": 3}})
    kept = tmp_path / "threshold-default.json"
    router = start_router(f"tcp/127.0.0.1:{free_port()}", timeout_s=30.0)
    try:
        cfg = _gate(tmp_path, router.endpoint)
        with connect(cfg, "gate", "gate-0") as node:
            first = GateService(cfg, node)
            try:
                first._on_obs(notice, time.monotonic())  # the first observation builds the agent and its Gate
                assert first.gate is not None and first.gate.threshold.tau == pytest.approx(0.1)
                first.gate.threshold.observe(np.array([True] * 300 + [False] * 200))  # as 500 settled steps
                tau, steps = first.gate.threshold.tau, first.gate.threshold.steps
                assert steps == 500 and tau != pytest.approx(0.1)
            finally:
                first.close()  # and at exit: the state goes to --hold-dir
            saved = load_threshold(kept)
            assert saved is not None and saved["steps"] == 500 and math.exp(saved["log_tau"]) == pytest.approx(tau)
            second = GateService(cfg, node)
            try:
                assert second.gate is None  # built with the agent, at the first observation
                second._on_obs(notice, time.monotonic())
                assert second.gate.threshold.steps == 500 and second.gate.threshold.tau == pytest.approx(tau)
                assert second.gate.threshold.budget() < cfg.intervention.budget_start  # the schedule went on too
            finally:
                second.close()
            kept.write_text(json.dumps({"log_tau": "x", "steps": 3}))
            with pytest.raises(ValueError, match=r"threshold-default.json: cannot read the takeover threshold.*delete"):
                GateService(cfg, node)
            assert json.loads(kept.read_text())["log_tau"] == "x"  # refused, not overwritten
    finally:
        router.stop()
    cfg_none = _gate(tmp_path / "fresh", "tcp/127.0.0.1:1")
    assert load_threshold(cfg_none.hold_dir / "threshold-default.json") is None  # no file: from --tau-risk
