"""Endpoint parsing and the zenoh configs built from it (no network)."""

from __future__ import annotations

import json

import pytest

from hiril.transport.session import check_endpoint, client_config, router_config


@pytest.mark.parametrize("ok", ["tcp/127.0.0.1:7447", "tcp/router.local:1", "tls/host-1:65535", "tcp/[::1]:7447"])
def test_valid_endpoints_pass(ok: str) -> None:
    assert check_endpoint(ok) == ok


@pytest.mark.parametrize("bad", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/host:0", "tcp/host:70000", "http/h:1",
                                 "tcp/a b:1"])
def test_bad_endpoints_say_the_expected_form(bad: str) -> None:
    with pytest.raises(ValueError, match="PROTO/HOST:PORT"):
        check_endpoint(bad)


def test_non_string_endpoint_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="tcp/127.0.0.1:7447"):
        check_endpoint(7447)  # type: ignore[arg-type]


def test_client_config_connects_in_client_mode_without_multicast() -> None:
    cfg = client_config("tcp/10.0.0.5:7447")
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/10.0.0.5:7447"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False


def test_router_config_listens_in_router_mode() -> None:
    cfg = router_config(["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"])
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"]
    with pytest.raises(ValueError, match="at least one listen endpoint"):
        router_config([])
