"""Fixture: the two-worker stack of stack_helpers.Stack, one per test module."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from stack_helpers import Stack


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("stack") / "run") as s:
        yield s


