"""Codec: round trips, and each rejection reason counted, never returned as a message."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter, encode
from hiril.transport.messages import (
    SCHEMA_VERSION,
    ActionCmd,
    Handback,
    Metrics,
    OperatorInput,
    StationMessage,
    StepObs,
    Transition,
    obs_from_bytes,
    obs_to_bytes,
)


def _obs(n: int = 8, value: float = 0.5) -> tuple[bytes, list[int]]:
    return obs_to_bytes(np.full(n, value, dtype=np.float32))


def _transition(**over: object) -> Transition:
    obs, shape = _obs()
    fields = dict(
        sender="gate0", worker="w0", episode=1, step=3, obs=obs, next_obs=obs, obs_shape=shape,
        action=[0.1, -0.2], action_rl=[0.3, 0.4], action_h=[0.1, -0.2], reward=0.5,
        reward_shaped=-0.5, terminated=False, truncated=False, du_rl=1.2, du_h=0.4, delta=1,
        source="human", station="s1", weight_version=7,
    )
    fields.update(over)
    return Transition(**fields)  # type: ignore[arg-type]


def test_step_obs_round_trip_keeps_scene_and_float32_obs() -> None:
    arr = np.arange(12, dtype=np.float32).reshape(3, 4) / 7
    data, shape = obs_to_bytes(arr)
    scene = {"ego": {"x": 1.5, "y": -2.0, "heading": 0.1}, "others": [{"x": 3.0, "y": 0.0}], "lanes": [[0.0, 1.0]]}
    msg = StepObs(sender="w0", episode=2, step=5, obs=data, obs_shape=shape, reward=0.25, scene=scene)
    out = Decoder(StepObs).decode(encode(msg))
    assert out == msg
    np.testing.assert_array_equal(obs_from_bytes(out.obs, out.obs_shape), arr)


def test_transition_round_trip() -> None:
    msg = _transition()
    assert Decoder(Transition).decode(encode(msg)) == msg


def test_union_decoder_returns_the_right_type() -> None:
    d = Decoder(StationMessage)
    inp = OperatorInput(sender="s1", worker="w0", epoch=2, seq=9, action=[0.0, 1.0])
    hb = Handback(sender="s1", worker="w0", epoch=2)
    assert isinstance(d.decode(encode(inp)), OperatorInput)
    assert isinstance(d.decode(encode(hb)), Handback)
    assert d.counter.total == 0


def _reject(decoder: Decoder, payload: bytes, reason: Reject, **kw: str) -> Rejected:
    before = decoder.counter.count(reason)
    out = decoder.decode(payload, **kw)
    assert isinstance(out, Rejected), out
    assert out.reason is reason, out
    assert decoder.counter.count(reason) == before + 1
    return out


def test_wrong_schema_version_is_rejected() -> None:
    d = Decoder(OperatorInput)
    msg = OperatorInput(sender="s1", worker="w0", epoch=1, seq=0, action=[0.0, 0.0], schema=SCHEMA_VERSION - 1)
    assert f"schema {SCHEMA_VERSION - 1}" in _reject(d, encode(msg), Reject.SCHEMA_VERSION).detail
    # A future schema with fields this build does not know is still a schema rejection.
    raw = msgspec.msgpack.encode({"t": "operator_input", "schema": SCHEMA_VERSION + 1, "sender": "s1", "new_field": 1})
    _reject(d, raw, Reject.SCHEMA_VERSION)


@pytest.mark.parametrize("payload", [b"", b"\xc1", b"\x92\x01", msgspec.msgpack.encode({"t": "operator_input"})])
def test_undecodable_payload_is_rejected(payload: bytes) -> None:
    _reject(Decoder(OperatorInput), payload, Reject.UNDECODABLE)


def test_message_of_another_type_is_rejected() -> None:
    d = Decoder(StationMessage)
    _reject(d, encode(Metrics(sender="s1", role="station", values={"a": 1.0})), Reject.WRONG_TYPE)


@pytest.mark.parametrize("action", [[math.nan, 0.0], [0.0, math.inf], [-math.inf, 0.0]])
def test_non_finite_action_is_rejected(action: list[float]) -> None:
    msg = OperatorInput(sender="s1", worker="w0", epoch=1, seq=0, action=action)
    _reject(Decoder(OperatorInput), encode(msg), Reject.NON_FINITE)


@pytest.mark.parametrize("action", [[1.0001, 0.0], [0.0, -1.5], [0.0], [0.0, 0.0, 0.0]])
def test_out_of_range_or_wrong_length_action_is_rejected(action: list[float]) -> None:
    msg = ActionCmd(sender="gate0", episode=0, step=0, seq=0, action=action)
    _reject(Decoder(ActionCmd), encode(msg), Reject.OUT_OF_RANGE)


def test_action_bounds_are_inclusive() -> None:
    msg = ActionCmd(sender="gate0", episode=0, step=0, seq=0, action=[-1.0, 1.0])
    assert isinstance(Decoder(ActionCmd).decode(encode(msg)), ActionCmd)


def test_reset_command_needs_no_action() -> None:
    msg = ActionCmd(sender="gate0", episode=0, step=0, seq=0, action=[], reset=True)
    assert isinstance(Decoder(ActionCmd).decode(encode(msg)), ActionCmd)


def test_non_finite_observation_or_reward_is_rejected() -> None:
    d = Decoder(StepObs)
    bad_obs, shape = obs_to_bytes(np.array([0.0, np.nan], dtype=np.float32))
    _reject(d, encode(StepObs(sender="w0", episode=0, step=0, obs=bad_obs, obs_shape=shape)), Reject.NON_FINITE)
    ok_obs, shape = _obs()
    _reject(d, encode(StepObs(sender="w0", episode=0, step=1, obs=ok_obs, obs_shape=shape, reward=math.nan)),
            Reject.NON_FINITE)


def test_observation_bytes_not_matching_shape_are_rejected() -> None:
    obs, _ = _obs(8)
    _reject(Decoder(StepObs), encode(StepObs(sender="w0", episode=0, step=0, obs=obs, obs_shape=[9])), Reject.BAD_SHAPE)


@pytest.mark.parametrize(
    ("over", "reason"),
    [
        ({"du_rl": math.nan}, Reject.NON_FINITE),
        ({"du_h": -0.1}, Reject.OUT_OF_RANGE),
        ({"action_h": [2.0, 0.0]}, Reject.OUT_OF_RANGE),
        ({"action_rl": [math.nan, 0.0]}, Reject.NON_FINITE),
        ({"reward_shaped": math.inf}, Reject.NON_FINITE),
        ({"delta": 2}, Reject.OUT_OF_RANGE),
    ],
)
def test_bad_transition_values_are_rejected(over: dict[str, object], reason: Reject) -> None:
    _reject(Decoder(Transition), encode(_transition(**over)), reason)


def test_transition_without_human_action_is_valid() -> None:
    msg = _transition(action_h=None, du_h=None, delta=0, source="rl", station="")
    assert Decoder(Transition).decode(encode(msg)) == msg


def test_unknown_sender_is_rejected() -> None:
    known = {"s1"}
    d = Decoder(OperatorInput, is_known_sender=known.__contains__)
    msg = OperatorInput(sender="intruder", worker="w0", epoch=1, seq=0, action=[0.0, 0.0])
    assert _reject(d, encode(msg), Reject.UNKNOWN_SENDER).sender == "intruder"
    known.add("intruder")
    assert isinstance(d.decode(encode(msg)), OperatorInput)


def test_sender_that_differs_from_the_key_is_rejected() -> None:
    msg = OperatorInput(sender="s2", worker="w0", epoch=1, seq=0, action=[0.0, 0.0])
    _reject(Decoder(OperatorInput), encode(msg), Reject.SENDER_MISMATCH, expected_sender="s1")


def test_counter_metrics_name_every_reason_and_total() -> None:
    c = RejectionCounter()
    d = Decoder(OperatorInput, counter=c)
    d.decode(b"")
    d.decode(encode(OperatorInput(sender="s", worker="w", epoch=1, seq=0, action=[5.0, 0.0])))
    m = c.as_metrics()
    assert m["transport/rejected/undecodable"] == 1.0
    assert m["transport/rejected/out_of_range"] == 1.0
    assert m["transport/rejected/total"] == 2.0
    assert {f"transport/rejected/{r.value}" for r in Reject} <= set(m)


def test_encode_refuses_non_messages_and_decoder_refuses_non_message_types() -> None:
    with pytest.raises(TypeError, match="Message"):
        encode({"t": "x"})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="Message subclasses"):
        Decoder(dict)
