"""Zenoh transport: key expressions, typed messages, codec, sessions.

- :mod:`hiril.transport.keys`: every key expression (``hiril/<run>/v1/...``).
- :mod:`hiril.transport.messages`: the versioned msgspec message Structs.
- :mod:`hiril.transport.codec`: encode; decode + validate with typed rejection reasons.
- :mod:`hiril.transport.session`: zenoh configs, client/router sessions, liveliness,
  bounded-queue subscribers (the only module here that imports zenoh).

This package's ``__init__`` imports no zenoh, so pure code (hiril.arbitration) can use
the codec's reasons without pulling the network stack in. Wire protocol: docs/protocol.md.
"""

from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter, encode
from hiril.transport.keys import SCHEMA_MAJOR, Keys
from hiril.transport.messages import SCHEMA_VERSION

__all__ = ["SCHEMA_MAJOR", "SCHEMA_VERSION", "Decoder", "Keys", "Reject", "Rejected", "RejectionCounter", "encode"]
