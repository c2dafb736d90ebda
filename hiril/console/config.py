"""Configuration of ``python -m hiril.console`` and its access rules (ARCHITECTURE.md §8).

The console binds to loopback unless told otherwise. On any other address it refuses
to start without an operator token (``--token`` or ``$HIRIL_CONSOLE_TOKEN``), and every
page that connects must present it (:func:`token_ok`, constant-time compare).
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
    """Address to serve the page on. Anything but loopback needs --token (or $HIRIL_CONSOLE_TOKEN)."""
    port: int = 8080
    """TCP port of the page (0: any free port; the READY line names the one bound)."""
    operator: str = ""
    """Default operator name shown in the login form (each browser still identifies itself)."""
    token: str = ""
    """Operator token/password every page must present; default $HIRIL_CONSOLE_TOKEN."""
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
    max_consoles: int = 16
    """Most pages (stations) served at once."""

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
        if not is_loopback(self.host) and not tok:
            raise ValueError(f"--host {self.host} is not a loopback address: set an operator token with "
                             f"--token or ${TOKEN_ENV} (or serve on --host 127.0.0.1)")
        if self.input_hz < 20:
            raise ValueError(f"--input-hz must be >= 20 (the lease heartbeat rule), got {self.input_hz}")
        if not 0.05 <= self.page_timeout_s <= 1.0:
            raise ValueError(f"--page-timeout-s must be in [0.05, 1.0] s, got {self.page_timeout_s}")
        if self.watch_hz < 0 or self.watch_hz > 20:
            raise ValueError(f"--watch-hz must be in [0, 20], got {self.watch_hz}")
        if self.max_consoles < 1:
            raise ValueError(f"--max-consoles must be >= 1, got {self.max_consoles}")

    @property
    def effective_token(self) -> str:
        """--token, else $HIRIL_CONSOLE_TOKEN, else "" (no token)."""
        return self.token or os.environ.get(TOKEN_ENV, "")
