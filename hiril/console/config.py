"""Configuration of ``python -m hiril.console`` and its access rules (ARCHITECTURE.md §8,
docs/console.md "People's access").

The console binds to loopback unless told otherwise. On any other address it refuses to start
(exit 2, saying what to do) unless

* people must log in: each operator with their own name and password (``--users FILE``, made
  with ``python -m hiril.console.users add``), or with one shared operator token (``--token`` or
  ``$HIRIL_CONSOLE_TOKEN``; every page presents it, :func:`token_ok`, constant-time compare); and
* what they send is encrypted: HTTPS (``--tls-cert`` + ``--tls-key``), or the user says a TLS
  proxy in front does it (``--insecure-http``).
"""

from __future__ import annotations

import hmac
import ipaddress
import os
import re
from dataclasses import dataclass

from hiril.transport.keys import check_id
from hiril.transport.service import ServiceConfig

TOKEN_ENV = "HIRIL_CONSOLE_TOKEN"
MIN_TOKEN_CHARS = 8
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,32}$")


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP literals (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name other than localhost: may resolve anywhere


def check_operator_name(name: str) -> str:
    """``name`` if it is 1-32 chars of ``A-Za-z0-9_.-`` (it becomes part of a station id), else ValueError."""
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"operator name {name!r}: use 1-32 characters from A-Z a-z 0-9 _ . -")
    return name


def token_ok(expected: str, given: object) -> bool:
    """Whether ``given`` matches the configured token (always True when none is configured)."""
    if not expected:
        return True
    return isinstance(given, str) and hmac.compare_digest(expected.encode(), given.encode())


@dataclass(frozen=True)
class ConsoleConfig(ServiceConfig):
    """The operator console: an HTTP + WebSocket server bridging browsers to a run."""

    host: str = "127.0.0.1"
    """Address to serve the page on. Anything but loopback needs --users or --token, and HTTPS (--tls-cert,
    --tls-key) or --insecure-http."""
    port: int = 8080
    """TCP port of the page (0: any free port; the READY line names the one bound)."""
    operator: str = ""
    """Default operator name shown in the login form (each browser still identifies itself)."""
    token: str = ""
    """One shared operator token every page must present; default $HIRIL_CONSOLE_TOKEN (see --users for
    one password per operator)."""
    console_id: str = ""
    """Prefix of this console's station ids (<console-id>-<operator>-<n>); default con-<hostname>-<pid>."""
    rank: int = 0
    """Preemption rank of this console's stations."""
    input_hz: float = 50.0
    """Lease heartbeat / input rate to the gate (>= 20 Hz)."""
    page_timeout_s: float = 0.25
    """A held control counts as released when the page has sent nothing for this long (s)."""
    watch_hz: float = 4.0
    """While holding nothing, fetch the watched worker's scene this often (0: off)."""
    grid_hz: float = 1.0
    """Refresh the page's grid of all live workers (a thumbnail each, with its DU) this often: one scene
    get per worker and page each time, which costs the worker about a SUMO step (0: no grid)."""
    max_consoles: int = 16
    """Most pages (stations) served at once."""
    users: str = ""
    """Users file (TOML, python -m hiril.console.users add NAME --file PATH): each operator logs in with their
    own name and password, and that name is the roster's operator. Instead of --token."""
    tls_cert: str = ""
    """PEM certificate (chain) to serve HTTPS with (with --tls-key)."""
    tls_key: str = ""
    """PEM private key of --tls-cert."""
    insecure_http: bool = False
    """Serve plain HTTP on a non-loopback --host (only behind a TLS proxy, or on a network you trust:
    passwords, tokens and session cookies cross it in the clear otherwise)."""
    login_max_failures: int = 5
    """Failed logins in a row (per operator name and per client address) before logins are refused for a while."""
    login_delay_s: float = 2.0
    """First refusal after --login-max-failures failures (s); doubles with every further failure."""
    login_delay_max_s: float = 300.0
    """Longest refusal (s)."""
    session_max_s: float = 43200.0
    """A login's session cookie is valid this long (s); a new login of the same operator ends it sooner."""
    practice: bool = False
    """Practice only: / opens the practice page, where each page drives a local env of its own with the
    same controls and alert, and gets a score per episode; nothing reaches a run (docs/console.md)."""
    practice_scenario: str = "0"
    """Scenario of the practice env (0-5, s0-s5, or a scenario spec)."""
    practice_seed: int = 0
    """A practice page's episode k resets with this seed + k."""
    practice_alert: str = "danger"
    """When practice asks for the person: "danger" (time to collision with the leader under 2 s, a gap under
    2 m, the road's edge within 0.4 m, the heading 0.35 rad off: hiril.operators.models.DangerMonitor),
    "always" (every step) or "du" (DU(s, pi(s)) of --practice-checkpoint's policy above its tau_risk)."""
    practice_checkpoint: str = ""
    """A run's checkpoint (runs/RUN/checkpoints/last.pt) whose greedy policy drives the practice car instead of
    the autopilot (with --practice-alert du: the gate's rule on that policy)."""
    review: str = ""
    """A run directory, or a folder of them, whose takeovers /review lists and plays back (exact replay of the
    logged episodes); with it, / opens the review page."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 <= self.port < 65536:
            raise ValueError(f"--port must be 0-65535, got {self.port}")
        if self.operator:
            check_operator_name(self.operator)
        if self.console_id:
            check_id(self.console_id, "--console-id")
            if len(self.console_id) > 24:
                raise ValueError(f"--console-id {self.console_id!r}: at most 24 characters (station ids are <= 64)")
        tok = self.effective_token
        if tok and len(tok) < MIN_TOKEN_CHARS:
            raise ValueError(f"the operator token must have at least {MIN_TOKEN_CHARS} characters")
        self._check_access()
        if self.input_hz < 20:
            raise ValueError(f"--input-hz must be >= 20 (the lease heartbeat rule), got {self.input_hz}")
        if not 0.05 <= self.page_timeout_s <= 1.0:
            raise ValueError(f"--page-timeout-s must be in [0.05, 1.0] s, got {self.page_timeout_s}")
        if self.watch_hz < 0 or self.watch_hz > 20:
            raise ValueError(f"--watch-hz must be in [0, 20], got {self.watch_hz}")
        if self.grid_hz < 0 or self.grid_hz > 10:
            raise ValueError(f"--grid-hz must be in [0, 10], got {self.grid_hz}")
        if self.max_consoles < 1:
            raise ValueError(f"--max-consoles must be >= 1, got {self.max_consoles}")
        if self.practice_alert not in ("danger", "always", "du"):
            raise ValueError(f"--practice-alert must be danger, always or du, got {self.practice_alert!r}")
        if self.practice_alert == "du" and not self.practice_checkpoint:
            raise ValueError("--practice-alert du needs a policy to score: give --practice-checkpoint PATH")
        if self.practice_checkpoint and not os.path.isfile(self.practice_checkpoint):
            raise ValueError(f"--practice-checkpoint {self.practice_checkpoint}: no such file (a run's "
                             "checkpoints/last.pt)")
        if self.review and not os.path.isdir(self.review):
            raise ValueError(f"--review {self.review}: no such directory (give a run directory, or a folder of them)")

    def _check_access(self) -> None:
        from hiril.console.access import tls_context  # (users imports this module)
        from hiril.console.users import load_users

        if self.users:
            if self.effective_token:
                src = "--token" if self.token else f"${TOKEN_ENV}"
                raise ValueError(f"--users and {src} are two ways to log in: give one (unset {src} to use --users)")
            if not load_users(self.users):
                raise ValueError(f"users file {self.users} has no users: add one with python -m hiril.console.users "
                                 f"add NAME --file {self.users}")
        if bool(self.tls_cert) != bool(self.tls_key):
            raise ValueError("HTTPS needs both --tls-cert and --tls-key")
        if self.tls_cert:
            if self.insecure_http:
                raise ValueError("--insecure-http does not go with --tls-cert: the console serves HTTPS")
            tls_context(self.tls_cert, self.tls_key)
        if not self.login_max_failures >= 1:
            raise ValueError(f"--login-max-failures must be >= 1, got {self.login_max_failures}")
        if not 0 < self.login_delay_s <= self.login_delay_max_s:
            raise ValueError(f"need 0 < --login-delay-s <= --login-delay-max-s, got {self.login_delay_s} and "
                             f"{self.login_delay_max_s}")
        if self.session_max_s <= 0:
            raise ValueError(f"--session-max-s must be > 0, got {self.session_max_s}")
        if is_loopback(self.host):
            return
        if not self.users and not self.effective_token:
            raise ValueError(f"--host {self.host} is not a loopback address: set operators' credentials with "
                             f"--users PATH (python -m hiril.console.users add NAME --file PATH) or an operator "
                             f"token with --token or ${TOKEN_ENV} (or serve on --host 127.0.0.1)")
        if not self.tls_cert and not self.insecure_http:
            raise ValueError(f"--host {self.host} is not a loopback address: serve HTTPS with --tls-cert PATH "
                             f"--tls-key PATH, or pass --insecure-http if a TLS proxy in front encrypts it "
                             f"(passwords and session cookies would cross the network in the clear)")

    @property
    def tls(self) -> bool:
        """Whether the console serves HTTPS."""
        return bool(self.tls_cert)

    @property
    def auth(self) -> str:
        """How pages log in: "users" (--users), "token" (--token / $HIRIL_CONSOLE_TOKEN) or "none" (loopback)."""
        return "users" if self.users else "token" if self.effective_token else "none"

    @property
    def effective_token(self) -> str:
        """--token, else $HIRIL_CONSOLE_TOKEN, else "" (no token)."""
        return self.token or os.environ.get(TOKEN_ENV, "")
