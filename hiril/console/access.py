"""People's access to the console: failed-login rate limits, login sessions, the TLS context.

Pure bookkeeping on an injected clock (no aiohttp): :class:`RateLimiter` counts failed logins
per key (the user, the client address) and refuses a key for a growing delay once it has failed
``max_failures`` times; :class:`Sessions` holds one session per operator, so a new login of an
operator revokes the one before (docs/console.md, "People's access": why takeover, not refusal).
"""

from __future__ import annotations

import hashlib
import secrets
import ssl
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

Clock = Callable[[], float]


def tls_context(cert: str, key: str) -> ssl.SSLContext:
    """A server-side TLS context (TLS 1.2+) with ``cert`` (PEM, chain allowed) and its private ``key``;
    ValueError that names the files when they cannot be loaded."""
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        ctx.load_cert_chain(cert, key)
    except (OSError, ssl.SSLError) as exc:
        raise ValueError(f"--tls-cert {cert} / --tls-key {key}: cannot load them ({exc}); give a PEM "
                         f"certificate (chain) and its unencrypted PEM private key") from None
    return ctx


@dataclass
class _Failures:
    count: int
    last: float


class RateLimiter:
    """Failed logins per key; after ``max_failures`` in a row a key is refused for
    ``delay_s * 2**(failures - max_failures)`` seconds after its last failure, at most ``max_delay_s``.

    A key's count is forgotten once it has had no failure for ``2 * max_delay_s`` (or on
    :meth:`succeeded`); at most ``max_entries`` keys are kept (the least recently failed go first),
    so a flood of made-up names or addresses cannot grow memory. Refused attempts are not counted:
    a person who waits out the delay gets in with the right password."""

    def __init__(self, max_failures: int = 5, delay_s: float = 2.0, max_delay_s: float = 300.0,
                 max_entries: int = 10_000, clock: Clock = time.monotonic) -> None:
        if max_failures < 1 or not 0 < delay_s <= max_delay_s or max_entries < 1:
            raise ValueError("need max_failures >= 1, 0 < delay_s <= max_delay_s and max_entries >= 1")
        self.max_failures, self.delay_s, self.max_delay_s = max_failures, delay_s, max_delay_s
        self.max_entries, self.clock = max_entries, clock
        self._keys: OrderedDict[Hashable, _Failures] = OrderedDict()

    def _entry(self, key: Hashable, now: float) -> _Failures | None:
        e = self._keys.get(key)
        if e is not None and now - e.last > 2 * self.max_delay_s:
            del self._keys[key]
            return None
        return e

    def delay(self, failures: int) -> float:
        """Seconds a key with ``failures`` failures in a row is refused after its last one (0: not refused)."""
        if failures < self.max_failures:
            return 0.0
        return min(self.max_delay_s, self.delay_s * 2.0 ** min(failures - self.max_failures, 60))

    def retry_after(self, *keys: Hashable) -> float:
        """Seconds until every one of ``keys`` may try again (0: now)."""
        now = self.clock()
        wait = 0.0
        for k in keys:
            e = self._entry(k, now)
            if e is not None:
                wait = max(wait, e.last + self.delay(e.count) - now)
        return wait

    def failed(self, *keys: Hashable) -> int:
        """Count one failure of each of ``keys``; the highest count among them."""
        now = self.clock()
        worst = 0
        for k in keys:
            e = self._entry(k, now)
            if e is None:
                e = self._keys[k] = _Failures(0, now)
            e.count, e.last = e.count + 1, now
            self._keys.move_to_end(k)
            worst = max(worst, e.count)
        while len(self._keys) > self.max_entries:
            self._keys.popitem(last=False)
        return worst

    def succeeded(self, *keys: Hashable) -> None:
        """Forget the failures of ``keys`` (a login that proved the password)."""
        for k in keys:
            self._keys.pop(k, None)

    def __len__(self) -> int:
        return len(self._keys)


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(eq=False)
class Session:
    """One login of one operator. ``token`` goes to the browser in the session cookie; the server
    keeps sessions by its SHA-256, so a lookup's timing says nothing about a valid token."""

    operator: str
    address: str
    created: float
    token: str = field(default_factory=lambda: secrets.token_urlsafe(32), repr=False)
    pages: set[Any] = field(default_factory=set)
    """The open pages (WebSockets) of this session, closed when it is revoked."""


class Sessions:
    """One session per operator: :meth:`login` of an operator who has one revokes it and says so."""

    def __init__(self, max_age_s: float = 12 * 3600.0, clock: Clock = time.monotonic) -> None:
        self.max_age_s, self.clock = max_age_s, clock
        self._by_digest: dict[str, Session] = {}
        self._by_operator: dict[str, Session] = {}

    def login(self, operator: str, address: str) -> tuple[Session, Session | None]:
        """A new session of ``operator`` and the one it revoked (None if there was none)."""
        old = self._by_operator.pop(operator, None)
        if old is not None:
            self._by_digest.pop(_digest(old.token), None)
        s = Session(operator, address, self.clock())
        self._by_digest[_digest(s.token)] = s
        self._by_operator[operator] = s
        return s, old

    def get(self, token: object) -> Session | None:
        """The live session of a cookie value (None: none, revoked, logged out or older than max_age_s)."""
        if not isinstance(token, str) or not token:
            return None
        s = self._by_digest.get(_digest(token))
        if s is not None and self.clock() - s.created > self.max_age_s:
            self.end(s)
            return None
        return s

    def end(self, s: Session) -> None:
        """Forget ``s`` (logout or expiry); a no-op for a session already gone."""
        if self._by_digest.get(_digest(s.token)) is s:
            del self._by_digest[_digest(s.token)]
        if self._by_operator.get(s.operator) is s:
            del self._by_operator[s.operator]

    def __len__(self) -> int:
        return len(self._by_digest)
