"""Fixtures of the console tests: one real stack per module, one headless Chromium per module."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from console_helpers import CHROMIUM, CHROMIUM_ARGS, ConsoleStack, have_browser

APT_LINE = "apt-get update && apt-get install -y chromium"


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not have_browser():
        pytest.skip(f"{CHROMIUM} is absent: install Debian's chromium ({APT_LINE})")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def stack(browser: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ConsoleStack]:
    s = ConsoleStack(tmp_path_factory.mktemp("console"))
    try:
        yield s
    finally:
        codes = s.close()
        assert codes["console"] == 0, f"the console did not exit cleanly: {codes}"
