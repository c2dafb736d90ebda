"""``python -m hiril.console``: the operator console for people (docs/console.md).

    python -m hiril.console --zenoh tcp/HOST:7447 [--host 127.0.0.1 --port 8080 --operator NAME]
    python -m hiril.console --zenoh tcp/HOST:7447 --host 0.0.0.0 --users users.toml --tls-cert C --tls-key K
    python -m hiril.console --practice                 # practice on a local env: no run, nothing trains
    python -m hiril.console --review runs/RUN          # a run's takeovers, played back (exact replay)

Serves the page on --host:--port (loopback by default; any other address needs logins,
--users or --token, and HTTPS, --tls-cert/--tls-key, or --insecure-http behind a TLS proxy)
and bridges every logged-in page to the run as its own operator station (kind "human").
Operators' users: python -m hiril.console.users add NAME --file users.toml. Prints
``hiril.console READY <console-id> http(s)://HOST:PORT/`` when it serves, exits 0 on
SIGTERM / SIGINT after ending every page's station.
"""

from __future__ import annotations

import asyncio
import logging
import signal
import sys

from aiohttp import web

from hiril.console.access import tls_context
from hiril.console.config import ConsoleConfig, is_loopback
from hiril.console.server import ConsoleServer
from hiril.transport.service import READY, default_id, parse_cli, setup_logging

log = logging.getLogger("hiril.console")


async def serve(cfg: ConsoleConfig) -> int:
    console_id = cfg.console_id or default_id("con")[:24].rstrip("-.")
    server = ConsoleServer(cfg, console_id)
    runner = web.AppRunner(server.app, access_log=None, handle_signals=False)
    await runner.setup()
    ssl_ctx = tls_context(cfg.tls_cert, cfg.tls_key) if cfg.tls else None
    site = web.TCPSite(runner, cfg.host, cfg.port, ssl_context=ssl_ctx)
    try:
        await site.start()
    except OSError as exc:
        log.error("cannot serve on %s:%d: %s (port in use? pass --port)", cfg.host, cfg.port, exc)
        await runner.cleanup()
        return 2
    port = runner.addresses[0][1]
    host = f"[{cfg.host}]" if ":" in cfg.host else cfg.host
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    scheme = "https" if cfg.tls else "http"
    if not cfg.tls and not is_loopback(cfg.host):
        log.warning("serving plain HTTP on %s (--insecure-http): logins and session cookies cross the network in "
                    "the clear unless a TLS proxy in front encrypts them", cfg.host)
    log.info("console %s serving %s://%s:%d/ for run %s at %s (logins: %s)", console_id, scheme, host, port, cfg.run,
             cfg.zenoh, cfg.auth)
    print(f"hiril.console {READY} {console_id} {scheme}://{host}:{port}/", flush=True)
    await stop.wait()
    log.info("shutting down")
    await server.close()
    await runner.cleanup()
    return 0


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(ConsoleConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    return asyncio.run(serve(cfg))


if __name__ == "__main__":
    sys.exit(main())
