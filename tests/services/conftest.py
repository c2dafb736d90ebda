"""Fixture: the two-worker stack of stack_helpers.Stack, one per test module."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from stack_helpers import Stack


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("stack") / "run") as s:
        yield s




@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    """A failed stack test's report carries the tail of every service log (CI keeps no files)."""
    report = yield
    if report.failed and call.when == "call":
        for s in {id(v): v for v in getattr(item, "funcargs", {}).values() if isinstance(v, Stack)}.values():
            for name, text in s.log_tails(40).items():
                report.sections.append((f"service log {name} (last 40 lines)", text))
    return report
