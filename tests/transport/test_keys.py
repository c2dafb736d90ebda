"""Key expressions: one prefix, versioned, ids that cannot widen a subscription."""

from __future__ import annotations

import pytest

from hiril.transport.keys import SCHEMA_MAJOR, Keys, check_id


def test_every_key_is_under_run_and_schema_major() -> None:
    k = Keys("exp1")
    keys = [
        k.obs("w0"), k.cmd("w0"), k.takeover_request, k.lease("s1"), k.station_input("s1"),
        k.station_status("s1"), k.transitions("w0"), k.weights_meta, k.weights_blob,
        k.metrics("gate", "g0"), k.roster, k.alive("sim", "w0"),
    ]
    assert all(key.startswith(f"hiril/exp1/v{SCHEMA_MAJOR}/") for key in keys)
    assert len(set(keys)) == len(keys)
    assert k.obs("w0") == "hiril/exp1/v1/sim/w0/obs"
    assert k.alive("station", "s1") == "hiril/exp1/v1/alive/station/s1"


@pytest.mark.parametrize("bad", ["", "a/b", "*", "a*", "$x", "a b", "x?y", "a#", "x" * 65])
def test_ids_with_wildcards_or_separators_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match="not a valid key chunk"):
        check_id(bad)
    with pytest.raises(ValueError):
        Keys(bad)


def test_non_string_id_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="must be a str"):
        Keys("r").obs(3)  # type: ignore[arg-type]


def test_parse_alive_round_trips_and_rejects_foreign_keys() -> None:
    k = Keys("r")
    assert k.parse_alive(k.alive("station", "console-1")) == ("station", "console-1")
    with pytest.raises(ValueError, match="not a liveliness key"):
        k.parse_alive("hiril/other/v1/alive/station/s")
    with pytest.raises(ValueError, match="role"):
        k.alive("pilot", "x")


def test_chunk_extracts_ids_from_keys() -> None:
    k = Keys("r")
    assert k.chunk(k.station_input("s7"), 1) == "s7"
    assert k.chunk(k.obs("w3"), 1) == "w3"
    with pytest.raises(ValueError):
        k.chunk("hiril/r/v2/sim/w/obs", 1)
