"""Fuzzed decoding: random and mutated MessagePack at every decoder the services use.

For each key's message type(s) (what hiril.sim, hiril.gate, hiril.learner, the stations and
the console decode), hypothesis throws random bytes, random MessagePack structures that carry a
valid type tag and schema, and valid messages with bytes flipped, cut or spliced. Whatever
comes in: no exception escapes ``Decoder.decode``, every refusal is a counted ``Rejected``
with a reason, and nothing accepted breaks the value rules (``validate`` holds for it).
"""

from __future__ import annotations

import math
import os

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hiril.transport.codec import Decoder, Rejected, encode, validate
from hiril.transport.messages import (
    SCHEMA_VERSION,
    ActionCmd,
    EpisodeAbort,
    Intention,
    LearnerProgress,
    LeaseNotice,
    Metrics,
    OperatorInput,
    Roster,
    StationMessage,
    StationStatus,
    StepObs,
    TakeoverRequest,
    Transition,
    TransitionMessage,
    WeightsMeta,
    obs_to_bytes,
)

OBS = obs_to_bytes(__import__("numpy").zeros(4, dtype="float32"))
VALID = [
    StepObs(sender="sim-0", episode=1, step=2, obs=OBS[0], obs_shape=OBS[1], reward=0.5, info={"success": False}),
    ActionCmd(sender="gate-0", episode=1, step=2, seq=3, action=[0.1, -0.2]),
    OperatorInput(sender="op-0", worker="sim-0", epoch=1, seq=4, action=[0.0, 1.0], active=True, step=2),
    Transition(sender="gate-0", worker="sim-0", episode=1, step=2, obs=OBS[0], next_obs=OBS[0], obs_shape=OBS[1],
               action=[0.1, 0.2], action_rl=[0.1, 0.2], action_h=None, reward=1.0, reward_shaped=0.0,
               terminated=False, truncated=False, du_rl=0.3, du_h=None, delta=0, source="rl", station="",
               weight_version=1, info={}),
    EpisodeAbort(sender="gate-0", worker="sim-0", episode=1, steps=3),
    WeightsMeta(sender="learner-0", version=2, sha256="ab" * 32, nbytes=10),
    LearnerProgress(sender="learner-0", received=10, updates=5, behind=3.0, limit=False),
    Metrics(sender="gate-0", role="gate", values={"gate/tau": 0.1}),
    StationStatus(sender="op-0", kind="expert", operator="expert", ready=True, watch="sim-0"),
    Intention(sender="gate-0", worker="sim-0", episode=1, step=2, dt=0.1, path=[[0.0, 0.0], [0.5, 0.1], [1.0, 0.3]],
              du=[0.2, 0.4], du_at=[0, 2], tau=0.1, every=2),
]
"""One valid message of each kind, the seeds of the mutations."""

DECODERS = {
    "sim/<w>/obs": StepObs, "sim/<w>/cmd": ActionCmd, "station input": StationMessage, "station lease": LeaseNotice,
    "station status": StationStatus, "transitions": TransitionMessage, "weights/meta": WeightsMeta,
    "learner/progress": LearnerProgress, "metrics": Metrics, "roster": Roster, "takeover/request": TakeoverRequest,
    "intention/<w>": Intention,
}
"""Key -> the type(s) its decoder takes, as the services declare them."""

TAGS = [m.__struct_config__.tag for m in
        (StepObs, ActionCmd, OperatorInput, Transition, EpisodeAbort, WeightsMeta, LearnerProgress, Metrics,
         StationStatus, Roster, TakeoverRequest, Intention)]

leaf = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True),
                 st.text(max_size=12), st.binary(max_size=32))
plain = st.recursive(leaf, lambda kids: st.one_of(st.lists(kids, max_size=5),
                                                  st.dictionaries(st.text(max_size=10), kids, max_size=6)),
                     max_leaves=10)
field_names = st.sampled_from(sorted({f for m in VALID for f in m.__struct_fields__}))


@st.composite
def tagged(draw: st.DrawFn) -> bytes:
    """A MessagePack map with a real tag and schema and fields of any value: reaches validation."""
    d = draw(st.dictionaries(field_names, plain, max_size=12))
    d["t"], d["schema"] = draw(st.sampled_from(TAGS)), SCHEMA_VERSION
    d.setdefault("sender", draw(st.text(max_size=10)))
    try:
        return msgspec.msgpack.encode(d)
    except (OverflowError, TypeError):
        return b"\xc1"  # ints msgpack cannot hold: the never-used byte instead


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    """A valid message's bytes with some flipped, cut or spliced."""
    raw = bytearray(encode(draw(st.sampled_from(VALID))))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(("flip", "cut", "splice")))
        i = draw(st.integers(0, max(0, len(raw) - 1)))
        if op == "flip" and raw:
            raw[i] ^= draw(st.integers(1, 255))
        elif op == "cut":
            raw = raw[:i]
        else:
            raw[i:i] = draw(st.binary(min_size=1, max_size=8))
    return bytes(raw)


payloads = st.one_of(st.binary(max_size=200), tagged(), mutated())
N = int(os.environ.get("HIRIL_FUZZ_EXAMPLES", "10000")) // len(DECODERS) + 1  # ~10,000 payloads in all


def _check(dec: Decoder, payload: bytes) -> None:
    before = dec.counter.total
    out = dec.decode(payload, key="fuzz")  # must not raise
    if isinstance(out, Rejected):
        assert out.reason is not None and dec.counter.total == before + 1
    else:
        assert validate(out) is None, f"accepted a message that breaks the value rules: {out!r}"
        for name in ("action", "action_rl"):
            if hasattr(out, name) and getattr(out, name) is not None and not getattr(out, "reset", False):
                assert all(math.isfinite(x) and -1 <= x <= 1 for x in getattr(out, name))


@pytest.mark.parametrize("key", sorted(DECODERS))
def test_no_payload_escapes_a_decoder_and_every_refusal_is_counted(key: str) -> None:
    dec = Decoder(DECODERS[key])

    @settings(max_examples=N, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(payloads)
    def run(payload: bytes) -> None:
        _check(dec, payload)

    run()


def test_the_mutation_seeds_are_valid_messages() -> None:
    for m in VALID:
        assert not isinstance(Decoder(type(m)).decode(encode(m)), Rejected), m
