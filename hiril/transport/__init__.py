"""Zenoh transport: key expressions, typed messages, codec, sessions.

- :mod:`hiril.transport.keys`: every key expression (``hiril/<run>/v1/...``).
- :mod:`hiril.transport.messages`: the versioned msgspec message Structs.
- :mod:`hiril.transport.codec`: encode; decode + validate with typed rejection reasons.
- :mod:`hiril.transport.session`: zenoh configs, client/router sessions, liveliness,
  bounded-queue subscribers (the only module here that imports zenoh).
- :mod:`hiril.transport.service`: what every service shares (common config fields, ids, the
  READY line, signals, metrics); :mod:`hiril.transport.station`: the station client;
  :mod:`hiril.transport.translog`: the durable transition log; :mod:`hiril.transport.weights`:
  the weights blob and its fetcher.

The rejection reasons and the action check are :mod:`hiril.checks` (pure), so the arbiter uses
them without this package. Wire protocol: docs/protocol.md.
"""

from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter, encode
from hiril.transport.keys import SCHEMA_MAJOR, Keys
from hiril.transport.messages import SCHEMA_VERSION

__all__ = ["SCHEMA_MAJOR", "SCHEMA_VERSION", "Decoder", "Keys", "Reject", "Rejected", "RejectionCounter", "encode"]
