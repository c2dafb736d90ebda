"""HTTP + WebSocket server of the operator console (aiohttp).

Routes: ``/`` the page, ``/static/*`` its files (hiril/console/static: plain JS and
canvas, nothing fetched from elsewhere), ``/config.json`` (default operator name, how pages
log in, the operator of this browser's session), ``/ws`` the page's WebSocket, and with
``--users`` ``POST /login`` {operator, password} (sets the session cookie) and ``POST /logout``.
The first WebSocket message must be ``{"t": "hello", "operator": NAME, "token": TOKEN}``
(with ``--users``: ``{"t": "hello"}`` from a browser holding a session cookie; the session
names the operator); a wrong token, name or session is answered with an ``error`` message and
close code 4401 / 4400. Each accepted page gets a :class:`hiril.console.bridge.PageStation`
with station id ``<console-id>-<operator>-<n>``. A new login of an operator ends the
session before it: its pages are told and closed with code 4409.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import math
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from aiohttp import WSCloseCode, WSMsgType, web

from hiril.console.access import RateLimiter, Session, Sessions
from hiril.console.bridge import PageStation, relay_page_messages
from hiril.console.config import ConsoleConfig, check_operator_name, token_ok
from hiril.console.practice import PracticePages, PracticeRules
from hiril.console.review import ReviewPages
from hiril.console.users import MAX_PASSWORD_CHARS, UsersFile, hash_password, verify_password

log = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
HELLO_TIMEOUT_S = 10.0
OUTBOX = 512  # messages queued for one page before the oldest scene updates are dropped
COOKIE = "hiril_session"
REVOKED = 4409  # close code of a page whose session a newer login of its operator ended


def same_origin(origin: str | None, host: str | None) -> bool:
    """A page may open the WebSocket only from this server's own origin (or a non-browser client: no Origin)."""
    if not origin:
        return True
    return bool(host) and urlparse(origin).netloc == host


class ConsoleServer:
    """The aiohttp application and the stations of its pages."""

    def __init__(self, cfg: ConsoleConfig, console_id: str) -> None:
        self.cfg, self.console_id = cfg, console_id
        self.pages: dict[str, PageStation] = {}
        self.sockets: set[web.WebSocketResponse] = set()
        self._n = itertools.count()
        self.users = UsersFile(cfg.users) if cfg.users else None
        self.sessions = Sessions(cfg.session_max_s)
        self.limiter = RateLimiter(cfg.login_max_failures, cfg.login_delay_s, cfg.login_delay_max_s)
        self._login_lock = asyncio.Lock()
        self._dummy_hash = hash_password("not a user's password") if self.users else ""  # unknown names cost the same
        self.app = web.Application(client_max_size=1 << 16)
        self.app.add_routes([web.get("/", self._index), web.get("/config.json", self._config),
                             web.get("/ws", self._ws), web.post("/login", self._login),
                             web.post("/logout", self._logout),
                             web.get("/favicon.ico", self._no_icon), web.static("/static", STATIC)])
        self.practice, self.review = PracticePages(self, PracticeRules.from_config(cfg)), ReviewPages(cfg.review)
        self.app.add_routes(self.practice.routes() + self.review.routes())  # /practice, /review (their modules)

    async def _index(self, _req: web.Request) -> web.FileResponse:
        if self.cfg.practice or self.cfg.review:  # --practice / --review: that page is the console's
            raise web.HTTPFound("/practice" if self.cfg.practice else "/review")
        return web.FileResponse(STATIC / "index.html")

    async def _no_icon(self, _req: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _config(self, req: web.Request) -> web.Response:
        session = self._session(req)
        return web.json_response({"operator": self.cfg.operator, "auth": self.cfg.auth,
                                  "token_required": self.cfg.auth == "token", "console": self.console_id,
                                  "user": session.operator if session else None})

    def _session(self, req: web.Request) -> Session | None:
        return self.sessions.get(req.cookies.get(COOKIE)) if self.users else None

    # -- --users: login, logout ----------------------------------------------------------
    async def _login(self, req: web.Request) -> web.Response:
        """POST /login {operator, password}: 200 + session cookie, 401 wrong, 429 rate-limited, 400 malformed."""
        if self.users is None:
            raise web.HTTPNotFound(text="this console has no --users: pages log in with the hello message")
        if not same_origin(req.headers.get("Origin"), req.host):
            raise web.HTTPForbidden(text="cross-origin login refused")
        try:
            d = await req.json()
            name, password = d["operator"], d["password"]
            if not isinstance(name, str) or not isinstance(password, str) or len(password) > MAX_PASSWORD_CHARS:
                raise TypeError
        except (ValueError, KeyError, TypeError):
            return web.json_response({"error": 'post JSON {"operator": NAME, "password": PASSWORD}'}, status=400)
        addr = req.remote or "?"
        shown = name[:40]
        try:
            check_operator_name(name)
            keys: tuple[tuple[str, str], ...] = (("user", name), ("addr", addr))
        except ValueError:
            keys = (("addr", addr),)  # a name no user can have: count it against the address only
        if (wait := self.limiter.retry_after(*keys)) > 0:  # (checked again under the lock)
            return self._limited(shown, addr, wait)
        async with self._login_lock:  # one check at a time: a burst of guesses cannot pass the limit together
            if (wait := self.limiter.retry_after(*keys)) > 0:
                return self._limited(shown, addr, wait)
            stored = self.users.get(name)
            ok = await asyncio.get_running_loop().run_in_executor(None, verify_password, password,
                                                                  stored or self._dummy_hash)
            if not ok or stored is None:
                n = self.limiter.failed(*keys)
                log.warning("failed login as %r from %s (%d failures in a row)", shown, addr, n)
                return web.json_response({"error": "wrong operator name or password"}, status=401)
            self.limiter.succeeded(("user", name))
        session, old = self.sessions.login(name, addr)
        if old is not None:
            log.warning("operator %s logged in from %s: their session from %s is revoked (one session per operator)",
                        name, addr, old.address)
            await self._end_pages(old, f"operator {name} logged in again from {addr}: this page's session ended")
        log.info("operator %s logged in from %s", name, addr)
        resp = web.json_response({"operator": name})
        resp.set_cookie(COOKIE, session.token, httponly=True, secure=self.cfg.tls, samesite="Strict", path="/",
                        max_age=int(self.cfg.session_max_s))
        return resp

    @staticmethod
    def _limited(name: str, addr: str, wait: float) -> web.Response:
        secs = max(1, math.ceil(wait))
        log.warning("refused a login as %r from %s: too many failed logins, %d s to wait", name, addr, secs)
        return web.json_response({"error": f"too many failed logins: try again in {secs} s", "retry_after_s": wait},
                                 status=429, headers={"Retry-After": str(secs)})

    async def _logout(self, req: web.Request) -> web.Response:
        if not same_origin(req.headers.get("Origin"), req.host):
            raise web.HTTPForbidden(text="cross-origin logout refused")
        session = self._session(req)
        if session is not None:
            self.sessions.end(session)
            log.info("operator %s logged out", session.operator)
            await self._end_pages(session, "logged out")
        resp = web.json_response({"operator": None})
        resp.del_cookie(COOKIE, path="/")
        return resp

    async def _end_pages(self, session: Session, why: str) -> None:
        """Tell the open pages of an ended session why and close them (their stations end with them)."""
        for ws in list(session.pages):
            try:
                await self._refuse(ws, REVOKED, why)
            except ConnectionError:
                pass
        session.pages.clear()

    async def _hello(self, ws: web.WebSocketResponse, session: Session | None) -> str | None:
        """The operator name of a valid hello, else None (the page was told why and the socket closed)."""
        try:
            msg = await ws.receive(timeout=HELLO_TIMEOUT_S)
            d = json.loads(msg.data) if msg.type == WSMsgType.TEXT else None
        except (asyncio.TimeoutError, ValueError):
            d = None
        if not isinstance(d, dict) or d.get("t") != "hello":
            await self._refuse(ws, 4400, 'send {"t": "hello", "operator": NAME, "token": TOKEN} first')
            return None
        if self.users is not None:  # the session cookie names the operator
            if session is None or self.sessions.get(session.token) is not session:
                await self._refuse(ws, 4401, "not logged in (or the session ended): log in with your name and "
                                             "password")
                return None
            return session.operator
        if not token_ok(self.cfg.effective_token, d.get("token")):
            log.warning("refused a page: wrong operator token")
            await self._refuse(ws, 4401, "wrong operator token")
            return None
        try:
            return check_operator_name(d.get("operator"))  # type: ignore[arg-type]
        except ValueError as exc:
            await self._refuse(ws, 4400, str(exc))
            return None

    @staticmethod
    async def _refuse(ws: web.WebSocketResponse, code: int, why: str) -> None:
        await ws.send_str(json.dumps({"t": "error", "fatal": True, "message": why}))
        await ws.close(code=code, message=why.encode()[:120])

    async def _ws(self, req: web.Request) -> web.StreamResponse:
        if not same_origin(req.headers.get("Origin"), req.host):
            raise web.HTTPForbidden(text="cross-origin WebSocket refused")
        session = self._session(req)
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=1 << 16)
        await ws.prepare(req)
        operator = await self._hello(ws, session)
        if operator is None:
            return ws
        if len(self.pages) >= self.cfg.max_consoles:
            await self._refuse(ws, 4429, f"this console serves at most {self.cfg.max_consoles} pages")
            return ws
        station_id = f"{self.console_id}-{operator}-{next(self._n)}"[:64]
        loop = asyncio.get_running_loop()
        outbox: asyncio.Queue[dict[str, Any]] = asyncio.Queue(OUTBOX)

        def put(msg: dict[str, Any]) -> None:
            if outbox.full() and msg.get("t") in ("scene", "intention"):
                return  # a slow page misses scene frames, never lease notices
            try:
                outbox.put_nowait(msg)
            except asyncio.QueueFull:
                log.warning("page %s is not reading: dropped a %s message", station_id, msg.get("t"))

        station = PageStation(self.cfg, station_id, operator, lambda m: loop.call_soon_threadsafe(put, m))
        try:
            await loop.run_in_executor(None, station.start)
        except ConnectionError as exc:
            await self._refuse(ws, 1011, str(exc))
            return ws
        self.pages[station_id] = station
        self.sockets.add(ws)
        if session is not None:
            session.pages.add(ws)
        log.info("page connected: operator %s is station %s", operator, station_id)
        sender = asyncio.create_task(self._send(ws, outbox))
        try:
            if session is not None and self.sessions.get(session.token) is not session:
                # a newer login of this operator came while the station started
                await self._refuse(ws, REVOKED, "a newer login of this operator ended this page's session")
            else:
                await ws.send_str(json.dumps({"t": "welcome", "station": station_id, "operator": operator}))
            await relay_page_messages(ws, station.page, put)
        finally:
            sender.cancel()
            self.sockets.discard(ws)
            if session is not None:
                session.pages.discard(ws)
            self.pages.pop(station_id, None)
            await loop.run_in_executor(None, station.close)
            log.info("page closed: station %s ended", station_id)
        return ws

    @staticmethod
    async def _send(ws: web.WebSocketResponse, outbox: asyncio.Queue[dict[str, Any]]) -> None:
        while not ws.closed:
            msg = await outbox.get()
            try:
                await ws.send_str(json.dumps(msg))
            except ConnectionError:
                return

    async def close(self) -> None:
        """End every page's station (its lease handed back), then close the pages' sockets with
        1001 "going away": aiohttp's cleanup would otherwise wait for open pages to leave."""
        loop = asyncio.get_running_loop()
        for station in list(self.pages.values()):
            await loop.run_in_executor(None, station.close)
        self.pages.clear()
        await self.practice.close()
        await loop.run_in_executor(None, self.review.close)
        for ws in list(self.sockets):
            await ws.close(code=WSCloseCode.GOING_AWAY, message=b"the console is shutting down")
        self.sockets.clear()
