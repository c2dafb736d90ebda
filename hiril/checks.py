"""The checks every layer shares: why an input is refused (:class:`Reject`) and what a valid action
is (:func:`check_action`). Pure: the arbiter (hiril.gate.arbitration) uses them as the wire codec
(hiril.transport.codec) does, without importing the network stack."""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable

__all__ = ["ACTION_DIM", "Reject", "check_action"]

ACTION_DIM = 2
"""Action = (steer, accel), each in [-1, 1]."""


class Reject(str, enum.Enum):
    """Why a message was rejected (the value is the metric name suffix)."""

    SCHEMA_VERSION = "schema_version"
    """``schema`` differs from SCHEMA_VERSION (an incompatible build)."""
    UNDECODABLE = "undecodable"
    """Not MessagePack, or fields missing / of the wrong type."""
    WRONG_TYPE = "wrong_type"
    """A valid message of a type this key does not carry."""
    NON_FINITE = "non_finite"
    """NaN or inf in an action, observation, reward or DU value."""
    OUT_OF_RANGE = "out_of_range"
    """Action component outside [-1, 1], wrong action length, or negative DU."""
    BAD_SHAPE = "bad_shape"
    """Observation bytes do not match obs_shape."""
    UNKNOWN_SENDER = "unknown_sender"
    """Sender id not in the receiver's roster (no liveliness token seen)."""
    SENDER_MISMATCH = "sender_mismatch"
    """``sender`` differs from the id in the key it was published on."""
    NOT_HOLDER = "not_holder"
    """A station acted on a worker it does not hold (arbitration)."""
    STALE_EPOCH = "stale_epoch"
    """Input for a lease of this station that has already ended (arbitration)."""
    PREEMPT_REFUSED = "preempt_refused"
    """PreemptRequest refused: requester busy/unready, rank not higher, or worker not held."""


def check_action(action: Iterable[float] | None, what: str = "action") -> tuple[Reject, str] | None:
    """None when ``action`` is ACTION_DIM finite floats in [-1, 1], else (reason, detail)."""
    values = list(action) if action is not None else []
    if len(values) != ACTION_DIM:
        return Reject.OUT_OF_RANGE, f"{what} has {len(values)} components, expected {ACTION_DIM} (steer, accel)"
    for v in values:
        if not math.isfinite(v):
            return Reject.NON_FINITE, f"{what} {values} has a NaN/inf component"
    for v in values:
        if not -1.0 <= v <= 1.0:
            return Reject.OUT_OF_RANGE, f"{what} {values} has a component outside [-1, 1]"
    return None
