"""The shipped secure router config (TLS + user/password + ACL) on a real router on loopback.

services/zenoh/make-secrets.sh makes a CA, the router certificate, the users and their
client configs; services/zenoh/router-secure.json5 is opened as a router with only its
paths and listen endpoint pointed at the test's directory.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from deploy_helpers import SERVICES, free_port

ROUTER_CONFIG = SERVICES / "zenoh" / "router-secure.json5"


@pytest.fixture(scope="module")
def secrets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("zenoh-secrets")
    out = subprocess.run(["bash", str(SERVICES / "zenoh" / "make-secrets.sh"), str(d)],
                         capture_output=True, text=True, timeout=60,
                         env={"PATH": "/usr/bin:/bin", "HIRIL_SECRETS_UID": "0"})
    assert out.returncode == 0, out.stderr
    return d


@pytest.fixture(scope="module")
def secure_router(secrets: Path) -> Iterator[str]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    cfg = zenoh.Config.from_file(str(ROUTER_CONFIG))
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    for key, name in (("listen_certificate", "router.pem"), ("listen_private_key", "router-key.pem"),
                      ("root_ca_certificate", "ca.pem")):
        cfg.insert_json5(f"transport/link/tls/{key}", json.dumps(str(secrets / name)))
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(secrets / "users.txt")))
    session = zenoh.open(cfg)
    try:
        yield endpoint
    finally:
        session.close()


def client(secrets: Path, endpoint: str, user: str, password: str | None = None) -> zenoh.Session:
    cfg = zenoh.Config.from_file(str(secrets / f"client-{user}.json5"))
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(secrets / "ca.pem")))
    if password is not None:
        cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return zenoh.open(cfg)


class Inbox:
    """Keys received by a subscriber; wait_for(key) bounded by a timeout."""

    def __init__(self) -> None:
        self.keys: list[str] = []
        self._cond = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.keys.append(str(sample.key_expr))
            self._cond.notify_all()

    def wait_for(self, key: str, timeout_s: float = 10.0) -> None:
        with self._cond:
            assert self._cond.wait_for(lambda: key in self.keys, timeout=timeout_s), f"{key} never arrived: {self.keys}"

    def warm_up(self, session: zenoh.Session, key: str, timeout_s: float = 10.0) -> None:
        """Put on ``key`` from ``session`` until one arrives (the subscription reached the router), then forget it."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while key not in self.keys:
                assert time.monotonic() < deadline, f"subscription for {key} never became active"
                session.put(key, b"warm-up")
                self._cond.wait_for(lambda: key in self.keys, timeout=0.1)
            self.keys.clear()


def test_make_secrets_writes_a_cert_for_the_router_names_and_a_client_config_per_user(secrets: Path) -> None:
    san = subprocess.run(["openssl", "x509", "-in", str(secrets / "router.pem"), "-noout", "-ext", "subjectAltName"],
                         capture_output=True, text=True, timeout=30).stdout
    assert "DNS:localhost" in san and "IP Address:127.0.0.1" in san and "DNS:router" in san
    users = dict(line.split(":", 1) for line in (secrets / "users.txt").read_text().split())
    assert set(users) == {"gate", "learner", "sim", "op-0", "op-1"}
    assert len(set(users.values())) == 5 and all(len(p) == 32 for p in users.values())
    assert users["op-0"] in (secrets / "client-op-0.json5").read_text()


def test_acl_stations_publish_only_their_own_input_and_only_the_gate_commands(secrets: Path,
                                                                                secure_router: str) -> None:
    gate, op0, sim = (client(secrets, secure_router, u) for u in ("gate", "op-0", "sim"))
    try:
        to_gate, to_sim = Inbox(), Inbox()
        subs = [gate.declare_subscriber("hiril/t/v1/station/*/input", to_gate),
                sim.declare_subscriber("hiril/t/v1/sim/w0/cmd", to_sim)]
        # Both subscriptions are active on the router before the checked puts.
        to_sim.warm_up(gate, "hiril/t/v1/sim/w0/cmd")
        to_gate.warm_up(op0, "hiril/t/v1/station/op-0/input")
        # Denied puts first, then an allowed one on the same route: once the allowed one
        # arrived, a denied one would have arrived before it.
        op0.put("hiril/t/v1/station/op-1/input", b"not mine")
        op0.put("hiril/t/v1/sim/w0/cmd", b"station command")
        op0.put("hiril/t/v1/station/op-0/input", b"mine")
        to_gate.wait_for("hiril/t/v1/station/op-0/input")
        gate.put("hiril/t/v1/sim/w0/cmd", b"gate command")
        to_sim.wait_for("hiril/t/v1/sim/w0/cmd")
        assert to_gate.keys == ["hiril/t/v1/station/op-0/input"]
        assert to_sim.keys == ["hiril/t/v1/sim/w0/cmd"]  # the gate's, not the station's
        for s in subs:
            s.undeclare()
    finally:
        for s in (gate, op0, sim):
            s.close()


def test_wrong_password_and_plain_tcp_are_refused(secrets: Path, secure_router: str) -> None:
    with pytest.raises(zenoh.ZError):
        client(secrets, secure_router, "op-1", password="wrong")
    plain = zenoh.Config()
    plain.insert_json5("mode", '"client"')
    plain.insert_json5("scouting/multicast/enabled", "false")
    plain.insert_json5("connect/endpoints", json.dumps([secure_router.replace("tls/", "tcp/")]))
    with pytest.raises(zenoh.ZError):
        zenoh.open(plain)


def test_project_sessions_read_the_secure_config_from_the_environment(
    secrets: Path, secure_router: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from hiril.transport.session import open_client

    text = (secrets / "client-op-1.json5").read_text().replace("/app/secrets/ca.pem", str(secrets / "ca.pem"))
    cfg_file = tmp_path / "client-op-1.json5"
    cfg_file.write_text(text)
    monkeypatch.setenv("HIRIL_ZENOH_CONFIG", str(cfg_file))
    session = open_client(secure_router, timeout_s=10)  # TLS + op-1's password from the file
    session.close()
    monkeypatch.setenv("HIRIL_ZENOH_CONFIG", str(tmp_path / "missing.json5"))
    with pytest.raises(FileNotFoundError, match="HIRIL_ZENOH_CONFIG"):
        open_client(secure_router, timeout_s=1)
    monkeypatch.delenv("HIRIL_ZENOH_CONFIG")
    with pytest.raises(ConnectionError):  # without the config: no TLS, no password -> refused
        open_client(secure_router.replace("tls/", "tcp/"), timeout_s=1)
