"""Console pieces without a browser: config/access rules, page-input checks, run tallies, and the
WebSocket login (a real console process on 127.0.0.1, a real aiohttp client, no router needed)."""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys

import aiohttp
import pytest

from hiril.console.bridge import clamp_action
from hiril.console.config import ConsoleConfig, is_loopback, token_ok
from hiril.console.progress import OperatorStats, RunProgress
from hiril.console.server import same_origin
from hiril.up import procs

pytestmark = pytest.mark.timeout(120)


def test_loopback_addresses() -> None:
    assert all(is_loopback(h) for h in ("127.0.0.1", "127.3.4.5", "::1", "[::1]", "localhost"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "192.168.1.10", "::", "example.org"))


def test_non_loopback_needs_a_token(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("HIRIL_CONSOLE_TOKEN", raising=False)
    with pytest.raises(ValueError, match="not a loopback address: set .* an operator token"):
        ConsoleConfig(host="0.0.0.0")
    # (plain HTTP on a public address also needs --insecure-http: tests/console/test_access.py)
    assert ConsoleConfig(host="0.0.0.0", token="s3cret-token", insecure_http=True).effective_token == "s3cret-token"
    monkeypatch.setenv("HIRIL_CONSOLE_TOKEN", "from-the-env")
    assert ConsoleConfig(host="192.168.1.10", insecure_http=True).effective_token == "from-the-env"
    with pytest.raises(ValueError, match="at least 8 characters"):
        ConsoleConfig(token="short")


@pytest.mark.parametrize("kwargs, match", [
    ({"port": 70000}, "--port"), ({"operator": "bad name!"}, "operator name"), ({"input_hz": 10}, ">= 20"),
    ({"page_timeout_s": 5}, "page-timeout"), ({"watch_hz": -1}, "watch-hz"), ({"console_id": "x" * 30}, "24"),
])
def test_bad_config_says_what_to_fix(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ConsoleConfig(**kwargs)


def test_cli_refuses_a_public_address_without_a_token() -> None:
    env = {k: v for k, v in __import__("os").environ.items() if k != "HIRIL_CONSOLE_TOKEN"}
    r = subprocess.run([sys.executable, "-m", "hiril.console", "--host", "0.0.0.0"], capture_output=True,
                       text=True, timeout=60, env=env)
    assert r.returncode == 2
    assert "not a loopback address" in r.stderr


def test_token_check() -> None:
    assert token_ok("", None) and token_ok("", "anything")
    assert token_ok("s3cret-token", "s3cret-token")
    assert not token_ok("s3cret-token", "s3cret-tokeX") and not token_ok("s3cret-token", None)
    assert not token_ok("s3cret-token", 12345678)


def test_same_origin() -> None:
    assert same_origin(None, "127.0.0.1:8080")
    assert same_origin("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert not same_origin("http://evil.example:8080", "127.0.0.1:8080")


def test_clamp_action() -> None:
    assert clamp_action(2, -3.5) == (1.0, -1.0)
    assert clamp_action(float("nan"), 0.25) == (0.0, 0.25)
    assert clamp_action(-0.5, math.inf) == (-0.5, 0.0)
    with pytest.raises(TypeError, match="steer"):
        clamp_action("left", 0)
    with pytest.raises(TypeError, match="accel"):
        clamp_action(0, True)


def test_run_progress_rates() -> None:
    p = RunProgress()
    for t in range(3):  # sim-0 episode 0: 3 RL steps, goal
        p.add("sim-0", 0, 0, t == 2, False, {"success": t == 2})
    for t in range(4):  # sim-1 episode 0: 4 steps, 2 human, collision
        p.add("sim-1", 0, int(t < 2), t == 3, False, {"collision": t == 3})
    p.add("sim-0", 1, 1, False, False, {})  # open episode: counts steps, not episodes
    p.abort("sim-0", 1)  # lost worker: an episode with neither success nor collision
    d = p.to_dict()
    assert d["episodes"] == 3 and d["steps"] == 8 and d["episode"] == 1
    assert d["success_rate"] == pytest.approx(1 / 3) and d["collision_rate"] == pytest.approx(1 / 3)
    assert d["episode_intervention_rate"] == pytest.approx(2 / 3)
    assert d["step_intervention_rate"] == pytest.approx(3 / 8)  # every episode has finished
    p.add("sim-1", 1, 0, False, False, {})  # an open episode's steps count, its rates not yet
    assert p.to_dict()["steps"] == 9 and p.to_dict()["step_intervention_rate"] == pytest.approx(3 / 8)
    p.abort("sim-9", 0)  # unknown episode: ignored
    assert p.to_dict()["episodes"] == 3


def test_operator_stats() -> None:
    s = OperatorStats()
    s.granted(10.0)
    assert s.to_dict(12.5)["seconds_in_control"] == pytest.approx(2.5)
    s.ended(13.0)
    s.granted(20.0)
    s.ended(21.0)
    s.ended(30.0)  # ending twice adds nothing
    assert s.to_dict(40.0) == {"takeovers": 2, "human_steps": 0, "seconds_in_control": pytest.approx(4.0)}


async def _hello(url: str, hello: object) -> tuple[dict, int | None]:
    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        await ws.send_str(json.dumps(hello))
        msg = await ws.receive(timeout=20)
        reply = json.loads(msg.data)
        await ws.receive(timeout=20)  # the close
        return reply, ws.close_code


def test_websocket_login_checks_token_and_name(tmp_path) -> None:
    p = procs.start("hiril.console", ["--zenoh", "tcp/127.0.0.1:9", "--port", "0", "--token", "s3cret-token",
                                      "--connect-timeout-s", "0.5", "--log-level", "WARNING"],
                    timeout_s=60, log_path=tmp_path / "console.log")
    try:
        url = next(x for x in p.lines if " READY " in x).split()[-1]
        ws_url = url.replace("http://", "ws://") + "ws"
        reply, code = asyncio.run(_hello(ws_url, {"t": "hello", "operator": "alice", "token": "wrong"}))
        assert reply == {"t": "error", "fatal": True, "message": "wrong operator token"} and code == 4401
        reply, code = asyncio.run(_hello(ws_url, {"t": "hello", "operator": "bad name", "token": "s3cret-token"}))
        assert "operator name" in reply["message"] and code == 4400
        reply, code = asyncio.run(_hello(ws_url, {"operator": "alice"}))
        assert "hello" in reply["message"] and code == 4400
        # Right token and name, but no router at tcp/127.0.0.1:9: the page is told, the console lives on.
        reply, code = asyncio.run(_hello(ws_url, {"t": "hello", "operator": "alice", "token": "s3cret-token"}))
        assert "no Zenoh router answered" in reply["message"] and code == 1011
        assert p.proc.poll() is None
        # The login page offers practice first, and that link leads to the practice page of this console.
        page, practice = asyncio.run(_get(url, url + "practice"))
        assert 'href="/practice"' in page and "Practice first" in page
        assert practice[0] == 200 and "practice" in practice[1].lower()
    finally:
        assert p.stop() == 0


async def _get(index_url: str, practice_url: str) -> tuple[str, tuple[int, str]]:
    async with aiohttp.ClientSession() as http:
        async with http.get(index_url) as r:
            page = await r.text()
        async with http.get(practice_url) as r:
            return page, (r.status, await r.text())


def test_up_starts_consoles_on_loopback_ports() -> None:
    from hiril.up.stack import UpConfig, child_args

    args = child_args(UpConfig(workers=1, operators=0, consoles=2, console_port=9100, listen="tcp/127.0.0.1:9999"))
    consoles = [a for m, a in args if m == "hiril.console"]
    assert len(consoles) == 2
    for k, a in enumerate(consoles):
        assert a[a.index("--port") + 1] == str(9100 + k) and a[a.index("--host") + 1] == "127.0.0.1"
        assert a[a.index("--console-id") + 1] == f"con-{k}" and a[a.index("--zenoh") + 1] == "tcp/127.0.0.1:9999"
    with pytest.raises(ValueError, match="--consoles"):
        UpConfig(consoles=-1)


async def _open_page_then_terminate(url: str, p: procs.ServiceProcess) -> tuple[dict, int | None, float]:
    """Log in a page, SIGTERM the console while it is open; (welcome, close code, seconds to close)."""
    import time

    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        await ws.send_str(json.dumps({"t": "hello", "operator": "alice", "token": ""}))
        welcome: dict = {}
        while welcome.get("t") != "welcome":
            welcome = json.loads((await ws.receive(timeout=30)).data)
        t0 = time.monotonic()
        p.proc.terminate()
        while (await ws.receive(timeout=20)).type == aiohttp.WSMsgType.TEXT:
            pass  # lease notices and scene frames until the close
        return welcome, ws.close_code, time.monotonic() - t0


def test_sigterm_with_a_page_open_closes_the_page_and_exits_at_once(tmp_path) -> None:
    from hiril.router import start_router

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    router = start_router(endpoint, timeout_s=30)
    p = procs.start("hiril.console", ["--zenoh", endpoint, "--port", "0", "--log-level", "WARNING"],
                    timeout_s=60, log_path=tmp_path / "console.log")
    try:
        url = next(x for x in p.lines if " READY " in x).split()[-1]
        welcome, code, took = asyncio.run(_open_page_then_terminate(url.replace("http://", "ws://") + "ws", p))
        assert welcome["station"].endswith("-alice-0")
        assert code == 1001  # going away: the page says the console ended, not that the network broke
        assert p.proc.wait(timeout=10) == 0
        assert took < 5.0, f"the page was closed {took:.1f} s after SIGTERM"  # not aiohttp's 60 s shutdown wait
    finally:
        p.stop()
        router.stop()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
