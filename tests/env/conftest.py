"""Shared helpers for the env tests: every env is closed, so each test starts with libsumo free
(the first live env of a process gets libsumo, further ones traci)."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import torch

import hiril.env  # noqa: F401  (registers the gymnasium ids)
from hiril.env import DriveEnv
from hiril.env.scenario import scenario_dir

torch.set_num_threads(1)


@pytest.fixture
def make_env() -> Iterator[Callable[..., DriveEnv]]:
    """Factory that closes every env it made (freeing libsumo, stopping sumo children) after the test."""
    made: list[DriveEnv] = []

    def factory(*args: Any, **kwargs: Any) -> DriveEnv:
        env = DriveEnv(*args, **kwargs)
        made.append(env)
        return env

    yield factory
    for env in made:
        env.close()


def base_spec(**overrides: Any) -> dict[str, Any]:
    """A valid spec dict (absolute SUMO paths) with no traffic; override any field."""
    d = scenario_dir()
    spec = {
        "name": "custom", "description": "test", "network": str(d / "net" / "road.net.xml"),
        "additional": str(d / "vtypes.add.xml"), "route": "main",
        "ego": {"s": 10.0, "lane": 1, "speed": 4.0}, "goal_distance_m": 100.0, "time_limit_s": 40.0,
        "traffic": [],
    }
    spec.update(overrides)
    return spec


@pytest.fixture(name="base_spec")
def base_spec_fixture() -> Callable[..., dict[str, Any]]:
    return base_spec


@pytest.fixture
def write_spec(tmp_path: Path) -> Callable[..., Path]:
    def write(spec: dict[str, Any] | str, name: str = "spec.json") -> Path:
        path = tmp_path / name
        path.write_text(spec if isinstance(spec, str) else json.dumps(spec))
        return path

    return write
