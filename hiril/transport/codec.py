"""Encode messages to MessagePack; decode and validate them on receipt.

A received payload becomes either the typed message or a :class:`Rejected` with a
:class:`Reject` reason. Rejected messages are never applied; each one is logged
(rate-limited) and counted in a :class:`RejectionCounter`, whose
:meth:`RejectionCounter.as_metrics` feeds the ``transport/rejected/<reason>`` metrics.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar, Union, get_args

import msgspec
import numpy as np

from hiril.checks import Reject, check_action
from hiril.transport.messages import (
    MAX_BATCH_STEPS,
    SCHEMA_VERSION,
    ActionCmd,
    Intention,
    LearnerProgress,
    LeaseGrant,
    Message,
    OperatorInput,
    StepBatch,
    StepObs,
    TakeoverRequest,
    TauState,
    Transition,
)

log = logging.getLogger(__name__)

T = TypeVar("T", bound=Message)


@dataclass(frozen=True)
class Rejected:
    """A message that was not accepted."""

    reason: Reject
    detail: str
    """Human-readable explanation, for the log."""
    key: str = ""
    """Key expression it arrived on."""
    sender: str = ""
    """Claimed sender, when it could be read."""


class RejectionCounter:
    """Thread-safe counts of rejections per reason, with rate-limited logging."""

    def __init__(self, log_first: int = 5, log_every: int = 100) -> None:
        if log_first < 0 or log_every < 1:
            raise ValueError("log_first must be >= 0 and log_every >= 1")
        self._counts: dict[Reject, int] = {r: 0 for r in Reject}
        self._lock = threading.Lock()
        self._log_first = log_first
        self._log_every = log_every

    def add(self, rejected: Rejected) -> Rejected:
        """Count ``rejected``, log it (first few per reason, then every log_every-th); return it."""
        with self._lock:
            self._counts[rejected.reason] += 1
            n = self._counts[rejected.reason]
        if n <= self._log_first or n % self._log_every == 0:
            log.warning(
                "rejected message (%s, #%d) on %r from %r: %s",
                rejected.reason.value, n, rejected.key, rejected.sender, rejected.detail,
            )
        return rejected

    def count(self, reason: Reject) -> int:
        """Rejections so far for ``reason``."""
        with self._lock:
            return self._counts[reason]

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def as_metrics(self, prefix: str = "transport/rejected/") -> dict[str, float]:
        """``{prefix + reason: count}`` for every reason, plus ``prefix + "total"``."""
        with self._lock:
            out = {prefix + r.value: float(c) for r, c in self._counts.items()}
        out[prefix + "total"] = float(sum(self._counts.values()))
        return out


_ENCODER = msgspec.msgpack.Encoder()


def encode(msg: Message) -> bytes:
    """MessagePack bytes of a message."""
    if not isinstance(msg, Message):
        raise TypeError(f"encode() takes a hiril.transport.messages.Message, got {type(msg).__name__}")
    return _ENCODER.encode(msg)


def _check_obs(data: bytes, shape: list[int], what: str) -> tuple[Reject, str] | None:
    if any(d <= 0 for d in shape):
        return Reject.BAD_SHAPE, f"{what}_shape {shape} has a non-positive dimension"
    n = math.prod(shape)  # of Python ints: np.prod costs ~20 us a call, twice per Transition
    if len(data) != 4 * n:
        return Reject.BAD_SHAPE, f"{what} has {len(data)} bytes, shape {shape} needs {4 * n} (float32)"
    if not np.isfinite(np.frombuffer(data, dtype="<f4")).all():
        return Reject.NON_FINITE, f"{what} contains NaN/inf"
    return None


def _check_finite(**values: float | None) -> tuple[Reject, str] | None:
    for name, v in values.items():
        if v is not None and not math.isfinite(v):
            return Reject.NON_FINITE, f"{name} is {v}"
    return None


def _check_du(**values: float | None) -> tuple[Reject, str] | None:
    bad = _check_finite(**values)
    if bad:
        return bad
    for name, v in values.items():
        if v is not None and v < 0:
            return Reject.OUT_OF_RANGE, f"{name} = {v} is negative (DU is a standard deviation)"
    return None


def validate(msg: Message) -> tuple[Reject, str] | None:
    """Value checks beyond the schema: None when ``msg`` may be applied, else (reason, detail)."""
    if isinstance(msg, OperatorInput):
        return check_action(msg.action)
    if isinstance(msg, ActionCmd):
        return None if msg.reset else check_action(msg.action)
    if isinstance(msg, StepObs):
        return (_check_finite(reward=msg.reward) or _check_obs(msg.obs, msg.obs_shape, "obs")
                or (check_action(msg.applied, "applied") if msg.applied else None)
                or (check_action(msg.a_rl, "a_rl") if msg.a_rl else None) or _check_du(du_rl=msg.du_rl))
    if isinstance(msg, Transition):
        return (
            check_action(msg.action, "action")
            or check_action(msg.action_rl, "action_rl")
            or (check_action(msg.action_h, "action_h") if msg.action_h is not None else None)
            or _check_finite(reward=msg.reward, reward_shaped=msg.reward_shaped)
            or _check_du(du_rl=msg.du_rl, du_h=msg.du_h)
            or _check_obs(msg.obs, msg.obs_shape, "obs")
            or _check_obs(msg.next_obs, msg.obs_shape, "next_obs")
            or (None if msg.delta in (0, 1) else (Reject.OUT_OF_RANGE, f"delta = {msg.delta}, expected 0 or 1"))
        )
    if isinstance(msg, StepBatch):
        return _check_batch(msg)
    if isinstance(msg, (TakeoverRequest, LeaseGrant)):
        return _check_du(du=msg.du)
    if isinstance(msg, TauState):
        return _check_finite(tau=msg.tau, log_tau=msg.log_tau)
    if isinstance(msg, LearnerProgress):
        return _check_finite(behind=msg.behind)
    if isinstance(msg, Intention):
        return _check_intention(msg)
    return None


def _check_batch(msg: StepBatch) -> tuple[Reject, str] | None:
    if not 1 <= len(msg.items) <= MAX_BATCH_STEPS:
        return Reject.OUT_OF_RANGE, f"a step batch carries 1-{MAX_BATCH_STEPS} transitions, got {len(msg.items)}"
    for i, tr in enumerate(msg.items):
        if tr.sender != msg.sender or tr.schema != msg.schema:
            return Reject.SENDER_MISMATCH, (f"items[{i}] claims sender {tr.sender!r} schema {tr.schema}, the batch "
                                            f"{msg.sender!r} schema {msg.schema}")
        bad = validate(tr)
        if bad is not None:
            return bad[0], f"items[{i}] (episode {tr.episode} step {tr.step}): {bad[1]}"
    return None


MAX_PATH_POINTS = 256


def _check_intention(msg: Intention) -> tuple[Reject, str] | None:
    n = len(msg.path)
    if not 1 <= n <= MAX_PATH_POINTS or any(len(p) != 2 for p in msg.path):
        return Reject.OUT_OF_RANGE, f"path must be 1-{MAX_PATH_POINTS} [x, y] points, got {n}"
    if not all(math.isfinite(v) for p in msg.path for v in p):
        return Reject.NON_FINITE, "path contains NaN/inf"
    if len(msg.du) != len(msg.du_at) or not msg.du_at or msg.du_at[0] != 0:
        return Reject.OUT_OF_RANGE, f"du_at must start at 0 and match du ({len(msg.du_at)} vs {len(msg.du)})"
    if any(b <= a for a, b in zip(msg.du_at, msg.du_at[1:])) or msg.du_at[-1] >= n:
        return Reject.OUT_OF_RANGE, f"du_at {msg.du_at} must increase strictly within the {n} path points"
    bad = _check_du(**{f"du[{i}]": v for i, v in enumerate(msg.du)}) or _check_finite(tau=msg.tau, dt=msg.dt)
    if bad:
        return bad
    if not msg.dt > 0 or msg.every < 1:
        return Reject.OUT_OF_RANGE, f"dt = {msg.dt} must be > 0 and every = {msg.every} >= 1"
    return None


class Decoder(Generic[T]):
    """Decodes and validates payloads of the message type(s) one key carries.

    Args:
        types: a message class, or a ``Union[...]`` of them (e.g. ``StationMessage``).
        counter: where rejections are counted (a new one when None).
        is_known_sender: predicate over sender ids (e.g. the liveliness roster);
            None accepts every sender.
    """

    def __init__(
        self,
        types: type[T] | Any,
        *,
        counter: RejectionCounter | None = None,
        is_known_sender: Callable[[str], bool] | None = None,
    ) -> None:
        members = get_args(types) or (types,)
        for m in members:
            if not (isinstance(m, type) and issubclass(m, Message)):
                raise TypeError(f"Decoder types must be Message subclasses or a Union of them, got {m!r}")
        self._types = Union[tuple(members)] if len(members) > 1 else members[0]  # noqa: UP007
        self._names = sorted(m.__struct_config__.tag for m in members)
        self._decoder = msgspec.msgpack.Decoder(self._types)
        self.counter = counter if counter is not None else RejectionCounter()
        self.is_known_sender = is_known_sender

    def decode(self, payload: bytes, *, key: str = "", expected_sender: str | None = None) -> T | Rejected:
        """The typed, validated message, or a counted :class:`Rejected`.

        ``expected_sender``: the id the key names (e.g. station id in station/<id>/input);
        a message claiming another sender is rejected (SENDER_MISMATCH)."""
        try:
            msg = self._decoder.decode(payload)
        except msgspec.ValidationError as exc:
            return self.counter.add(self._diagnose(payload, key, str(exc)))
        except (msgspec.DecodeError, TypeError, ValueError) as exc:
            return self.counter.add(Rejected(Reject.UNDECODABLE, f"not MessagePack: {exc}", key))
        sender = msg.sender
        if msg.schema != SCHEMA_VERSION:
            return self.counter.add(Rejected(
                Reject.SCHEMA_VERSION, f"schema {msg.schema}, this build speaks {SCHEMA_VERSION}", key, sender))
        if expected_sender is not None and sender != expected_sender:
            return self.counter.add(Rejected(
                Reject.SENDER_MISMATCH, f"sender {sender!r} published on the key of {expected_sender!r}", key, sender))
        if self.is_known_sender is not None and not self.is_known_sender(sender):
            return self.counter.add(Rejected(
                Reject.UNKNOWN_SENDER, f"sender {sender!r} has no liveliness token in this run", key, sender))
        bad = validate(msg)
        if bad is not None:
            return self.counter.add(Rejected(bad[0], bad[1], key, sender))
        return msg

    def _diagnose(self, payload: bytes, key: str, error: str) -> Rejected:
        try:
            loose = msgspec.msgpack.decode(payload)
        except Exception:  # noqa: BLE001 - any failure here means undecodable
            loose = None
        if not isinstance(loose, dict):
            return Rejected(Reject.UNDECODABLE, f"not a message map: {error}", key)
        sender = loose.get("sender", "")
        sender = sender if isinstance(sender, str) else ""
        schema = loose.get("schema", SCHEMA_VERSION)
        if schema != SCHEMA_VERSION:
            return Rejected(Reject.SCHEMA_VERSION, f"schema {schema!r}, this build speaks {SCHEMA_VERSION}", key,
                            sender)
        tag = loose.get("t")
        if isinstance(tag, str) and tag not in self._names:
            return Rejected(Reject.WRONG_TYPE, f"type {tag!r} on a key that carries {self._names}", key, sender)
        return Rejected(Reject.UNDECODABLE, f"invalid fields: {error}", key, sender)
