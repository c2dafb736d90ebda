"""services/healthcheck.py and services/smoke_check.py against a real router on loopback."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from deploy_helpers import free_port, load_script

from hiril.router import RouterProcess, start_router
from hiril.transport.keys import Keys
from hiril.transport.messages import Metrics
from hiril.transport.session import Node

health = load_script("healthcheck")
smoke = load_script("smoke_check")


@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    r = start_router(f"tcp/127.0.0.1:{free_port()}", timeout_s=30.0)
    try:
        yield r
    finally:
        r.stop()


def test_router_healthcheck_is_ok_on_a_listening_router_and_not_on_a_closed_port(router: RouterProcess) -> None:
    port = router.endpoint.rsplit(":", 1)[1]
    assert health.router_up(f"tcp/0.0.0.0:{port}", timeout_s=2.0)
    assert not health.router_up(f"tcp/127.0.0.1:{free_port()}", timeout_s=2.0)
    with pytest.raises(ValueError, match="PROTO/HOST:PORT"):
        health.router_up("127.0.0.1:7447", timeout_s=1.0)


def test_token_healthcheck_finds_the_process_by_role_and_id(router: RouterProcess) -> None:
    keys = Keys("hc")
    with Node.connect(router.endpoint, keys, "sim", "sim-abc", timeout_s=10.0) as node:
        node.announce()
        deadline = time.monotonic() + 10.0
        while not health.token_present(router.endpoint, "hc", "sim", "sim-abc", 2.0):
            assert time.monotonic() < deadline, "token of sim-abc never seen"
            time.sleep(0.1)
        assert health.token_present(router.endpoint, "hc", "sim", None, 2.0)
        assert not health.token_present(router.endpoint, "hc", "sim", "sim-other", 2.0)
        assert not health.token_present(router.endpoint, "hc", "gate", None, 2.0)
        assert not health.token_present(router.endpoint, "other-run", "sim", None, 2.0)


def test_healthcheck_main_exit_codes_and_own_ident(router: RouterProcess, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HIRIL_LISTEN", router.endpoint)
    assert health.main(["router", "--timeout-s", "2"]) == 0
    monkeypatch.setenv("HIRIL_ZENOH", router.endpoint)
    monkeypatch.setenv("HIRIL_RUN", "hc-main")
    monkeypatch.setenv("HIRIL_IDENT_FILE", str(tmp_path / "ident"))
    assert health.own_ident() is None
    (tmp_path / "ident").write_text("op-0123456789ab\n")
    assert health.own_ident() == "op-0123456789ab"
    assert health.main(["operator", "--timeout-s", "1"]) == 1  # nothing declared yet
    with Node.connect(router.endpoint, Keys("hc-main"), "station", "op-0123456789ab", timeout_s=10.0) as node:
        node.announce()
        deadline = time.monotonic() + 10.0
        while health.main(["operator", "--timeout-s", "1"]) != 0:
            assert time.monotonic() < deadline, "operator healthcheck never turned ok"


def test_parse_need_accepts_role_metric_and_refuses_the_rest() -> None:
    assert smoke.parse_need("learner:train/updates") == ("learner", "train/updates")
    for bad in ("learner", "nobody:x", "gate:"):
        with pytest.raises(ValueError, match="ROLE:METRIC"):
            smoke.parse_need(bad)


def _publish_metrics(endpoint: str, run: str, values: dict[str, float], stop: threading.Event) -> None:
    with Node.connect(endpoint, Keys(run), "learner", "learner-0", timeout_s=10.0) as node:
        key = node.keys.metrics("learner", "learner-0")
        while not stop.is_set():
            node.publish(key, Metrics(sender="learner-0", role="learner", values=values, step=1, t_ns=time.time_ns()))
            stop.wait(0.2)


def test_smoke_check_passes_once_every_need_is_positive_and_fails_on_timeout(
        router: RouterProcess, capsys: pytest.CaptureFixture[str]) -> None:
    stop = threading.Event()
    t = threading.Thread(target=_publish_metrics, daemon=True,
                         args=(router.endpoint, "sc", {"train/updates": 3.0, "replay/size": 0.0}, stop))
    t.start()
    try:
        assert smoke.main(["--zenoh", router.endpoint, "--run", "sc", "--timeout-s", "20",
                           "--need", "learner:train/updates"]) == 0
        assert '"ok": true' in capsys.readouterr().out.strip().splitlines()[-1]
        # A metric that stays 0, and one nobody publishes: not met within the bound.
        assert smoke.main(["--zenoh", router.endpoint, "--run", "sc", "--timeout-s", "2",
                           "--need", "learner:replay/size", "--need", "gate:human/grants"]) == 1
        last = capsys.readouterr().out.strip().splitlines()[-1]
        assert '"ok": false' in last and '"gate:human/grants": 0.0' in last
    finally:
        stop.set()
        t.join(timeout=10)
