"""HTTP + WebSocket server of the operator console (aiohttp).

Routes: ``/`` the page, ``/static/*`` its files (hiril/console/static: plain JS and
canvas, nothing fetched from elsewhere), ``/config.json`` (default operator name,
whether a token is needed), ``/ws`` the page's WebSocket. The first WebSocket message
must be ``{"t": "hello", "operator": NAME, "token": TOKEN}``; a wrong token or name is
answered with an ``error`` message and close code 4401 / 4400. Each accepted page gets a
:class:`hiril.console.bridge.PageStation` with station id ``<console-id>-<operator>-<n>``.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from aiohttp import WSCloseCode, WSMsgType, web

from hiril.console.bridge import PageStation
from hiril.console.config import ConsoleConfig, check_operator_name, token_ok

log = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
HELLO_TIMEOUT_S = 10.0
OUTBOX = 512  # messages queued for one page before the oldest scene updates are dropped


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
        self.app = web.Application()
        self.app.add_routes([web.get("/", self._index), web.get("/config.json", self._config),
                             web.get("/ws", self._ws),
                             web.get("/favicon.ico", self._no_icon), web.static("/static", STATIC)])

    async def _index(self, _req: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC / "index.html")

    async def _no_icon(self, _req: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _config(self, _req: web.Request) -> web.Response:
        return web.json_response({"operator": self.cfg.operator, "token_required": bool(self.cfg.effective_token),
                                  "console": self.console_id})

    async def _hello(self, ws: web.WebSocketResponse) -> str | None:
        """The operator name of a valid hello, else None (the page was told why and the socket closed)."""
        try:
            msg = await ws.receive(timeout=HELLO_TIMEOUT_S)
            d = json.loads(msg.data) if msg.type == WSMsgType.TEXT else None
        except (asyncio.TimeoutError, ValueError):
            d = None
        if not isinstance(d, dict) or d.get("t") != "hello":
            await self._refuse(ws, 4400, 'send {"t": "hello", "operator": NAME, "token": TOKEN} first')
            return None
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
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=1 << 16)
        await ws.prepare(req)
        operator = await self._hello(ws)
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
        log.info("page connected: operator %s is station %s", operator, station_id)
        sender = asyncio.create_task(self._send(ws, outbox))
        await ws.send_str(json.dumps({"t": "welcome", "station": station_id, "operator": operator}))
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    d = json.loads(msg.data)
                    if not isinstance(d, dict):
                        raise TypeError("a page message must be a JSON object")
                    station.page(d)
                except (ValueError, TypeError) as exc:
                    put({"t": "error", "fatal": False, "message": str(exc)})
        finally:
            sender.cancel()
            self.sockets.discard(ws)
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
        for ws in list(self.sockets):
            await ws.close(code=WSCloseCode.GOING_AWAY, message=b"the console is shutting down")
        self.sockets.clear()
