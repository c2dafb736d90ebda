"""Container healthcheck: exit 0 when this container's HiRIL process is up, else 1.

    python /app/services/healthcheck.py ROLE        # ROLE: router sim gate learner operator

- router: a TCP connect to the port of ``$HIRIL_LISTEN`` on loopback succeeds.
- others: the process's liveliness token ``hiril/<run>/v1/alive/<role>/<id>`` is on the
  router (a liveliness get through ``$HIRIL_ZENOH``), i.e. it connected and declared
  itself: the id services/entrypoint.sh chose (``$HIRIL_IDENT_FILE``, default /tmp/hiril-ident: sim-<container id>,
  op-<container id>) when it chose one, else any token of the role.
Every wait is bounded (``--timeout-s``, default 5 s).
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import sys

ROLE_OF = {"sim": "sim", "gate": "gate", "learner": "learner", "operator": "station"}
"""Service name -> liveliness role (an operator station's role is "station")."""


IDENT_FILE = "/tmp/hiril-ident"
"""Where services/entrypoint.sh writes the worker / station id it made up ($HIRIL_IDENT_FILE overrides)."""


def own_ident(path: str | None = None) -> str | None:
    """The id the entrypoint chose for this container's process, or None."""
    path = path or os.environ.get("HIRIL_IDENT_FILE", IDENT_FILE)
    try:
        with open(path) as f:
            return f.read().strip() or None
    except FileNotFoundError:
        return None


def router_up(listen: str, timeout_s: float) -> bool:
    """Can we connect to the port of ``listen`` (tcp/HOST:PORT) on loopback?"""
    m = re.match(r"^[a-z]+/(.+):(\d+)$", listen)
    if not m:
        raise ValueError(f"HIRIL_LISTEN={listen!r} is not PROTO/HOST:PORT, e.g. tcp/0.0.0.0:7447")
    host = m.group(1)
    host = "127.0.0.1" if host in ("0.0.0.0", "[::]") else host.strip("[]")
    try:
        with socket.create_connection((host, int(m.group(2))), timeout=timeout_s):
            return True
    except OSError:
        return False


def token_present(endpoint: str, run: str, role: str, ident: str | None, timeout_s: float) -> bool:
    """Is a liveliness token of ``role`` (and id ``ident`` when given) declared on the router?"""
    import zenoh

    from hiril.transport.keys import Keys
    from hiril.transport.session import client_config

    keys = Keys(run)
    session = zenoh.open(client_config(endpoint))
    try:
        replies = session.liveliness().get(keys.alive_all(role), timeout=timeout_s)
        for reply in replies:
            if reply.ok is None:
                continue
            _role, found = keys.parse_alive(str(reply.ok.key_expr))
            if ident is None or found == ident:
                return True
        return False
    finally:
        session.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("role", choices=["router", *ROLE_OF])
    p.add_argument("--timeout-s", type=float, default=5.0)
    a = p.parse_args(argv)
    if a.role == "router":
        ok = router_up(os.environ.get("HIRIL_LISTEN", "tcp/127.0.0.1:7447"), a.timeout_s)
    else:
        ident = own_ident() if a.role in ("sim", "operator") else None
        ok = token_present(os.environ.get("HIRIL_ZENOH", "tcp/127.0.0.1:7447"), os.environ.get("HIRIL_RUN", "default"),
                           ROLE_OF[a.role], ident, a.timeout_s)
    print(f"healthcheck {a.role}: {'ok' if ok else 'NOT ready'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
