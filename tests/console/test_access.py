"""People's access to the console (docs/console.md "People's access"): scrypt hashes and the users
file, the failed-login rate limiter and the sessions on a fake clock, the bind rules; then a real
console process serving HTTPS with a self-signed certificate (made here with openssl) and a users
file, a Zenoh router (no gate or sim: a login's station only has to announce itself), and Debian's
headless Chromium driven by playwright: a right and a wrong password, the rate limit, and a second
browser logging in as the same operator (it takes over; the first page's session is revoked)."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from console_helpers import free_port, wait_until

from hiril.console.access import RateLimiter, Sessions
from hiril.console.config import ConsoleConfig
from hiril.console.users import (
    UsersFile,
    hash_password,
    load_users,
    parse_hash,
    read_password,
    save_users,
    verify_password,
)
from hiril.router import start_router
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import Keys
from hiril.transport.messages import StationStatus
from hiril.transport.session import Node
from hiril.up import procs

pytestmark = pytest.mark.timeout(240)

RUN = "access"
PASSWORDS = {"alice": "alice-correct-horse", "bob": "bob-battery-staple"}
DELAY_S = 4.0  # --login-delay-s of the browser tests: long enough to see the refusal, short enough to wait out


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


# -- hashing and the users file -----------------------------------------------------------
def test_a_hash_verifies_its_password_only_and_a_tampered_hash_fails() -> None:
    h = hash_password("correct horse")
    assert h.startswith("scrypt$16384$8$1$") and "correct horse" not in h
    assert verify_password("correct horse", h)
    assert not verify_password("correct hors", h) and not verify_password("", h)
    assert hash_password("correct horse") != h  # a fresh random salt per hash
    _, n, r, p, salt, key = h.split("$")

    def flip(s: str) -> str:  # another base64 character in the middle: other bytes
        i = len(s) // 2
        return s[:i] + ("A" if s[i] != "A" else "B") + s[i + 1:]

    for tampered in (f"scrypt${n}${r}${p}${flip(salt)}${key}", f"scrypt${n}${r}${p}${salt}${flip(key)}",
                     f"scrypt$8192${r}${p}${salt}${key}", f"scrypt${n}$4${p}${salt}${key}"):
        assert not verify_password("correct horse", tampered)
    for bad in ("", "plain-text-password", f"bcrypt${n}${r}${p}${salt}${key}", f"scrypt$1000${r}${p}${salt}${key}",
                f"scrypt$1048576$64$16${salt}${key}", f"scrypt${n}${r}${p}${salt}$AAAA",
                f"scrypt$x${r}${p}${salt}${key}"):
        with pytest.raises(ValueError, match="password_hash"):
            verify_password("correct horse", bad)
    assert parse_hash(h)[:3] == (16384, 8, 1)


def test_users_file_round_trip_and_bad_files_say_what_to_fix(tmp_path: Path) -> None:
    f = tmp_path / "users.toml"
    save_users(f, {"alice": hash_password("alice-pass"), "bob.b": hash_password("bob-pass")})
    assert f.stat().st_mode & 0o777 == 0o600
    users = load_users(f)
    assert set(users) == {"alice", "bob.b"} and verify_password("bob-pass", users["bob.b"])
    with pytest.raises(ValueError, match="does not exist: make it with python -m hiril.console.users add"):
        load_users(tmp_path / "nope.toml")
    for text, match in (("[users", "cannot read it as TOML"), ('[users."alice"]\npw = "x"\n', "password_hash"),
                        ('[users."bad name"]\npassword_hash = "x"\n', "operator name"),
                        ('[users."alice"]\npassword_hash = "md5$x"\n', "scrypt"), ("[other]\n", "only")):
        f.write_text(text)
        with pytest.raises(ValueError, match=match):
            load_users(f)


def test_the_users_file_is_reread_when_it_changes_and_a_bad_edit_keeps_the_old_users(tmp_path: Path) -> None:
    f = tmp_path / "users.toml"
    save_users(f, {"alice": hash_password("alice-pass")})
    uf = UsersFile(f)
    assert uf.get("alice") and uf.get("bob") is None
    save_users(f, {"alice": hash_password("alice-pass"), "bob": hash_password("bob-pass")})
    os.utime(f, ns=(time.time_ns() + 10**9, time.time_ns() + 10**9))  # a new mtime even on a coarse clock
    assert uf.get("bob") and len(uf) == 2
    f.write_text("[users")
    os.utime(f, ns=(time.time_ns() + 2 * 10**9, time.time_ns() + 2 * 10**9))
    assert uf.get("bob") and len(uf) == 2


def test_users_cli_adds_a_user_from_stdin_and_refuses_what_it_should(tmp_path: Path) -> None:
    f = tmp_path / "users.toml"

    def cli(*args: str, stdin: str = "") -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "hiril.console.users", *args, "--file", str(f)], input=stdin,
                              capture_output=True, text=True, timeout=60)

    r = cli("add", "alice", stdin="alice-secret-1\n")
    assert r.returncode == 0 and "added alice" in r.stdout, r.stderr
    assert verify_password("alice-secret-1", load_users(f)["alice"])
    assert "alice-secret-1" not in f.read_text()
    r = cli("add", "alice", stdin="other-secret\n")
    assert r.returncode == 2 and "--replace" in r.stderr
    assert cli("add", "alice", "--replace", stdin="alice-secret-2\n").returncode == 0
    assert verify_password("alice-secret-2", load_users(f)["alice"])
    r = cli("add", "bob", stdin="short\n")
    assert r.returncode == 2 and "8 to 1024 characters" in r.stderr
    r = cli("add", "bad name!", stdin="long-enough\n")
    assert r.returncode == 2 and "operator name" in r.stderr
    assert cli("list").stdout.split() == ["alice"]
    assert cli("remove", "alice").returncode == 0 and load_users(f) == {}
    with pytest.raises(ValueError, match="8 to 1024"):
        read_password(io.StringIO("\n"))


# -- rate limiter and sessions (fake clock) -------------------------------------------------
def test_failed_logins_are_refused_for_a_growing_delay_after_max_failures() -> None:
    clock = FakeClock()
    rl = RateLimiter(max_failures=5, delay_s=2.0, max_delay_s=30.0, clock=clock)
    user, addr = ("user", "bob"), ("addr", "10.0.0.7")
    for k in range(1, 5):
        assert rl.failed(user, addr) == k
        assert rl.retry_after(user, addr) == 0.0  # 4 failures: still allowed
    assert rl.failed(user, addr) == 5
    assert rl.retry_after(user, addr) == pytest.approx(2.0)  # 5th: refused for 2 s
    assert rl.retry_after(("user", "alice")) == 0.0 and rl.retry_after(("addr", "10.0.0.8")) == 0.0
    clock.t += 1.5
    assert rl.retry_after(user) == pytest.approx(0.5)  # the right password does not help meanwhile
    clock.t += 0.5
    assert rl.retry_after(user, addr) == 0.0  # waited it out
    rl.failed(user, addr)
    assert rl.retry_after(user) == pytest.approx(4.0)  # 6th: doubled
    rl.failed(user, addr)
    assert rl.retry_after(user) == pytest.approx(8.0)
    for _ in range(10):
        rl.failed(user)
    assert rl.retry_after(user) == pytest.approx(30.0)  # capped at max_delay_s
    rl.succeeded(user)
    assert rl.retry_after(user) == 0.0 and rl.retry_after(addr) == pytest.approx(8.0)  # the address is still counted
    clock.t += 60.0 + 0.1  # no failure for 2 x max_delay_s: forgotten
    assert rl.retry_after(addr) == 0.0 and rl.failed(addr) == 1


def test_the_rate_limiter_keeps_at_most_max_entries() -> None:
    clock = FakeClock()
    rl = RateLimiter(max_failures=1, delay_s=5.0, max_delay_s=5.0, max_entries=100, clock=clock)
    rl.failed(("user", "alice"))
    for i in range(1000):  # a flood of made-up names
        clock.t += 0.001
        rl.failed(("user", f"u{i}"))
        assert len(rl) <= 100
    assert rl.retry_after(("user", "u999")) > 0 and rl.retry_after(("user", "alice")) == 0.0  # oldest went first
    with pytest.raises(ValueError):
        RateLimiter(delay_s=10.0, max_delay_s=1.0)


def test_one_session_per_operator_a_new_login_revokes_the_old_one() -> None:
    clock = FakeClock()
    ss = Sessions(max_age_s=100.0, clock=clock)
    a1, old = ss.login("alice", "10.0.0.1")
    assert old is None and ss.get(a1.token) is a1 and len(a1.token) >= 40
    b, _ = ss.login("bob", "10.0.0.2")
    a2, old = ss.login("alice", "10.0.0.3")
    assert old is a1 and ss.get(a1.token) is None and ss.get(a2.token) is a2 and ss.get(b.token) is b
    assert ss.get("") is None and ss.get(None) is None and ss.get(a2.token + "x") is None
    ss.end(a1)  # ending a revoked session leaves the new one alone
    assert ss.get(a2.token) is a2
    clock.t += 100.5
    assert ss.get(a2.token) is None and len(ss) == 1  # expired; bob's (also old) goes on its next lookup


# -- the bind rules ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, str]:
    """A self-signed certificate for localhost / 127.0.0.1 (openssl; the cryptography package is not installed)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is absent: apt-get install -y openssl")
    d = tmp_path_factory.mktemp("tls")
    cert, key = d / "cert.pem", d / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
                    "-keyout", str(key), "-out", str(cert), "-days", "2", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1"], check=True, capture_output=True,
                   timeout=60)
    return str(cert), str(key)


@pytest.fixture(scope="module")
def users_file(tmp_path_factory: pytest.TempPathFactory) -> str:
    f = tmp_path_factory.mktemp("users") / "users.toml"
    save_users(f, {name: hash_password(pw) for name, pw in PASSWORDS.items()})
    return str(f)


def test_a_public_address_needs_logins_and_tls_or_insecure_http(monkeypatch: pytest.MonkeyPatch,
                                                                certs: tuple[str, str], users_file: str) -> None:
    monkeypatch.delenv("HIRIL_CONSOLE_TOKEN", raising=False)
    cert, key = certs
    with pytest.raises(ValueError, match="not a loopback address: set operators' credentials with --users"):
        ConsoleConfig(host="0.0.0.0")
    with pytest.raises(ValueError, match="not a loopback address: serve HTTPS with --tls-cert PATH --tls-key PATH"):
        ConsoleConfig(host="0.0.0.0", users=users_file)
    assert ConsoleConfig(host="0.0.0.0", users=users_file, tls_cert=cert, tls_key=key).tls
    assert ConsoleConfig(host="0.0.0.0", users=users_file, insecure_http=True).auth == "users"
    assert ConsoleConfig(host="0.0.0.0", token="s3cret-token", tls_cert=cert, tls_key=key).auth == "token"
    for kwargs, match in (({"tls_cert": cert}, "both --tls-cert and --tls-key"),
                          ({"tls_cert": key, "tls_key": key}, "cannot load them"),
                          ({"tls_cert": cert, "tls_key": key, "insecure_http": True}, "does not go with"),
                          ({"users": users_file, "token": "s3cret-token"}, "two ways to log in"),
                          ({"login_delay_s": 0}, "login-delay"), ({"login_max_failures": 0}, "login-max-failures")):
        with pytest.raises(ValueError, match=match):
            ConsoleConfig(**kwargs)
    r = subprocess.run([sys.executable, "-m", "hiril.console", "--host", "0.0.0.0", "--users", users_file],
                       capture_output=True, text=True, timeout=60,
                       env={k: v for k, v in os.environ.items() if k != "HIRIL_CONSOLE_TOKEN"})
    assert r.returncode == 2 and "--tls-cert PATH --tls-key PATH, or pass --insecure-http" in r.stderr


# -- a real console over HTTPS, in headless Chromium -------------------------------------------------
@dataclass
class AccessConsole:
    url: str
    log: Path
    statuses: list[tuple[str, StationStatus]]
    proc: procs.ServiceProcess


@pytest.fixture(scope="module")
def console(browser: Any, certs: tuple[str, str], users_file: str,
            tmp_path_factory: pytest.TempPathFactory) -> Iterator[AccessConsole]:
    logs = tmp_path_factory.mktemp("access")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(endpoint, timeout_s=30)
    p = node = None
    try:
        p = procs.start("hiril.console", ["--zenoh", endpoint, "--run", RUN, "--port", "0", "--console-id", "con",
                                          "--users", users_file, "--tls-cert", certs[0], "--tls-key", certs[1],
                                          "--login-delay-s", str(DELAY_S), "--log-level", "INFO"],
                        timeout_s=120, log_path=logs / "console.log")
        url = next(x for x in p.lines if " READY " in x).split()[-1]
        node = Node.connect(endpoint, Keys(RUN), "station", "watcher")
        q, dec = node.subscribe(node.keys.station_status_all, 4096), Decoder(StationStatus)
        statuses: list[tuple[str, StationStatus]] = []
        c = AccessConsole(url, logs / "console.log", statuses, p)

        import threading

        stop = threading.Event()

        def pump() -> None:
            while not stop.wait(0.02):
                for it in q.drain():
                    m = dec.decode(it.payload, key=it.key)
                    if not isinstance(m, Rejected):
                        statuses.append((node.keys.chunk(it.key, 1), m))

        t = threading.Thread(target=pump, daemon=True)
        t.start()
        yield c
        stop.set()
        t.join(5)
    finally:
        if node is not None:
            node.close()
        code = p.stop() if p is not None else 0
        router.stop()
    assert code == 0, "the console did not exit cleanly"


def new_page(browser: Any) -> Any:
    ctx = browser.new_context(ignore_https_errors=True)  # the test's self-signed certificate
    return ctx.new_page()


def try_login(page: Any, operator: str, password: str) -> int:
    """Fill the form and press Connect; the HTTP status of POST /login (200 ok, 401 wrong, 429 limited)."""
    page.evaluate("window.hiril.loginStatus = 0")
    page.fill("#operator", operator)
    page.fill("#password", password)
    page.click("#connect")
    page.wait_for_function("window.hiril.loginStatus !== 0", timeout=30_000)
    return int(page.evaluate("window.hiril.loginStatus"))


def log_in(page: Any, console: AccessConsole, operator: str) -> str:
    page.goto(console.url)
    page.wait_for_function("window.hiril.auth === 'users'", timeout=30_000)
    assert try_login(page, operator, PASSWORDS[operator]) == 200
    page.wait_for_function("window.hiril.station !== ''", timeout=30_000)
    return str(page.evaluate("window.hiril.station"))


@pytest.fixture(scope="module")
def alice(browser: Any, console: AccessConsole) -> Iterator[Any]:
    page = new_page(browser)
    page.station = log_in(page, console, "alice")
    yield page
    page.context.close()


def test_the_page_is_served_over_https_and_the_right_password_logs_alice_in(console: AccessConsole,
                                                                               alice: Any) -> None:
    assert console.url.startswith("https://127.0.0.1:")
    assert alice.url.startswith("https://")
    assert alice.evaluate("!document.getElementById('password-row').hidden"
                          " && document.getElementById('token-row').hidden")  # --users: name + password
    assert alice.station.startswith("con-alice-") and alice.evaluate("window.hiril.operator") == "alice"
    cookie = next(c for c in alice.context.cookies() if c["name"] == "hiril_session")
    assert cookie["httpOnly"] and cookie["secure"] and cookie["sameSite"] == "Strict"
    assert len(cookie["value"]) >= 40
    assert alice.evaluate("document.cookie") == ""  # HttpOnly: the page's scripts cannot read it
    # The operator's login name is what the station announces: the roster's "operator" column.
    got = wait_until(lambda: [m for sid, m in console.statuses if sid == alice.station], 30, "alice's station status")
    assert got[-1].operator == "alice" and got[-1].kind == "human"


def test_a_wrong_password_is_refused_counted_logged_then_rate_limited_even_with_the_right_one(
        browser: Any, console: AccessConsole) -> None:
    page = new_page(browser)
    try:
        page.goto(console.url)
        page.wait_for_function("window.hiril.auth === 'users'", timeout=30_000)
        wrong = [f"bob-wrong-guess-{k}" for k in range(5)]
        for k, pw in enumerate(wrong):
            assert try_login(page, "bob", pw) == 401, k
            assert "wrong operator name or password" in page.inner_text("#login-error")
            assert page.evaluate("window.hiril.station") == ""
        t_fifth = time.monotonic()
        status = try_login(page, "bob", PASSWORDS["bob"])  # the right one, right after the 5th failure
        if time.monotonic() - t_fifth < DELAY_S - 0.5:  # (a machine too loaded to ask within the delay skips this)
            assert status == 429
            assert "too many failed logins: try again in" in page.inner_text("#login-error")
            assert page.evaluate("window.hiril.station") == ""
        # After the delay the right password gets in.
        deadline = time.monotonic() + DELAY_S + 30
        while (status := try_login(page, "bob", PASSWORDS["bob"])) == 429 and time.monotonic() < deadline:
            time.sleep(0.5)
        assert status == 200
        page.wait_for_function("window.hiril.station.startsWith('con-bob-')", timeout=30_000)
        text = console.log.read_text()
        fails = [line for line in text.splitlines() if "failed login as 'bob' from 127.0.0.1" in line]
        assert len(fails) == 5 and all(" WARNING " in line for line in fails)
        assert "(5 failures in a row)" in fails[-1]
        assert "refused a login as 'bob' from 127.0.0.1: too many failed logins" in text or status != 429
        for secret in [*wrong, *PASSWORDS.values()]:  # no password ever reaches the log
            assert secret not in text
    finally:
        page.context.close()


def test_a_second_browser_logging_in_as_alice_takes_over_and_revokes_the_first(
        browser: Any, console: AccessConsole, alice: Any) -> None:
    """Chosen behaviour (docs/console.md): one session per operator; a new login with the password
    takes over and the first browser's session is revoked, its page told and closed (4409)."""
    old_station = alice.station
    second = new_page(browser)
    try:
        new_station = log_in(second, console, "alice")
        assert new_station != old_station and new_station.startswith("con-alice-")
        alice.wait_for_function("window.hiril.closeCode === 4409", timeout=30_000)
        assert "logged in again from 127.0.0.1" in alice.inner_text("#login-error")
        assert alice.is_visible("#login") and alice.is_hidden("#main")
        # The first browser's cookie no longer opens a station, neither on a reload nor on a raw WebSocket.
        assert alice.evaluate("fetch('/config.json').then(r => r.json()).then(c => c.user)") is None
        reply = alice.evaluate("""new Promise((resolve) => {
            const ws = new WebSocket('wss://' + location.host + '/ws');
            ws.onopen = () => ws.send(JSON.stringify({t: 'hello'}));
            ws.onmessage = (ev) => resolve(JSON.parse(ev.data));
            setTimeout(() => resolve(null), 20000); })""")
        assert reply and reply["fatal"] and "not logged in" in reply["message"]
        alice.reload()
        alice.wait_for_function("window.hiril.auth === 'users'", timeout=30_000)
        time.sleep(0.5)
        assert alice.evaluate("window.hiril.station") == "" and alice.is_visible("#login")
        # The second browser's page lives on as alice's station.
        assert second.evaluate("window.hiril.state") != "closed"
        assert second.evaluate("fetch('/config.json').then(r => r.json()).then(c => c.user)") == "alice"
        text = console.log.read_text()
        assert "operator alice logged in from 127.0.0.1: their session from 127.0.0.1 is revoked" in text
        wait_until(lambda: f"station {old_station} ended" in console.log.read_text(), 15,
                   "the first page's station to end")
    finally:
        second.context.close()
