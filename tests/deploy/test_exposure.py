"""Secure by default: a router other machines can reach needs TLS + credentials or an explicit --insecure.

The table of docs/deployment.md ("Secure by default"), checked on the library function, on the
real ``python -m hiril.router`` and ``hiril.up`` command lines (a refused listen exits 2 before
anything listens, so no test here opens a non-loopback port), and on the compose entrypoint."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_entrypoint import dry_run

from hiril.transport.session import CONFIG_ENV, check_exposure, is_loopback


@pytest.mark.parametrize("host,loop", [("127.0.0.1", True), ("127.3.2.1", True), ("localhost", True),
                                       ("[::1]", True), ("0.0.0.0", False), ("[::]", False),
                                       ("10.1.2.3", False), ("stack.example", False)])
def test_loopback_is_this_machine_only(host: str, loop: bool) -> None:
    assert is_loopback(host) is loop


@pytest.mark.parametrize("listen,config,insecure,exposed_on,ok", [
    ("tcp/127.0.0.1:7447", False, False, "", True),
    ("tcp/0.0.0.0:7447", False, False, "", False),
    ("tcp/0.0.0.0:7447", True, False, "", False),        # credentials without TLS travel in clear
    ("tcp/10.0.0.5:7447", False, True, "", True),        # the user's explicit choice
    ("tls/0.0.0.0:7447", True, False, "", True),         # the secure overlay
    ("tls/0.0.0.0:7447", False, False, "", False),       # TLS with no certificates or users named
    ("tcp/0.0.0.0:7447", False, False, "127.0.0.1", True),   # a bridge publishing on loopback
    ("tcp/127.0.0.1:7447", False, False, "0.0.0.0", False),  # published on every interface
])
def test_exposure_table(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, listen: str, config: bool,
                        insecure: bool, exposed_on: str, ok: bool) -> None:
    if config:
        monkeypatch.setenv(CONFIG_ENV, str(tmp_path / "router.json5"))
    else:
        monkeypatch.delenv(CONFIG_ENV, raising=False)
    if ok:
        assert check_exposure(listen, insecure, exposed_on) == listen
    else:
        with pytest.raises(ValueError, match="refusing to listen") as err:
            check_exposure(listen, insecure, exposed_on)
        for fix in ("127.0.0.1", "--insecure", "compose.secure.yaml"):  # the message says what to do
            assert fix in str(err.value)


def _run(module: str, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != CONFIG_ENV}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=60, env=env)


def test_router_refuses_an_open_listen_on_every_interface_with_exit_2() -> None:
    out = _run("hiril.router", "--listen", "tcp/0.0.0.0:7447")
    assert out.returncode == 2, out
    assert "refusing to listen on tcp/0.0.0.0:7447" in out.stderr and "--insecure" in out.stderr
    assert "READY" not in out.stdout  # nothing listened


def test_up_refuses_an_open_listen_before_starting_anything(tmp_path: Path) -> None:
    out = _run("hiril.up", "--listen", "tcp/0.0.0.0:7447", "--run-dir", str(tmp_path / "run"), "--seconds", "1")
    assert out.returncode == 2, out
    assert "refusing to listen" in out.stderr
    assert "READY" not in out.stdout and not (tmp_path / "run").exists()


def test_router_help_documents_the_switch() -> None:
    out = _run("hiril.router", "--help")
    assert out.returncode == 0 and "--insecure" in out.stdout and "--exposed-on" in out.stdout


def test_compose_router_defaults_to_loopback_and_passes_the_switches(tmp_path: Path) -> None:
    rc, cmd, _ = dry_run(tmp_path, "router")
    assert rc == 0 and cmd == "python -m hiril.router --listen tcp/127.0.0.1:7447"
    rc, cmd, _ = dry_run(tmp_path, "router", HIRIL_LISTEN="tcp/0.0.0.0:7447", HIRIL_INSECURE="1",
                         HIRIL_EXPOSED_ON="127.0.0.1")
    assert rc == 0 and cmd.split() == ["python", "-m", "hiril.router", "--exposed-on", "127.0.0.1", "--insecure",
                                       "--listen", "tcp/0.0.0.0:7447"]
    rc, cmd, _ = dry_run(tmp_path, "router", HIRIL_INSECURE="0")
    assert "--insecure" not in cmd


def test_compose_files_bind_loopback_unless_told() -> None:
    root = Path(__file__).resolve().parents[2]
    compose = "\n".join(line for line in (root / "compose.yaml").read_text().splitlines()
                        if not line.lstrip().startswith("#"))
    assert "HIRIL_LISTEN: tcp/${HIRIL_BIND:-127.0.0.1}:" in compose
    assert "0.0.0.0" not in compose
    bridge = (root / "services" / "compose.bridge.yaml").read_text()
    assert '"${HIRIL_BIND:-127.0.0.1}:${HIRIL_PORT:-7447}:${HIRIL_PORT:-7447}"' in bridge
    assert "HIRIL_EXPOSED_ON: ${HIRIL_BIND:-127.0.0.1}" in bridge
