"""Review tests: recorded files (module-scoped) and one Chromium per module for browser tests."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from groundstation.record.synthetic import SyntheticSession
from tests.review.helpers import Written, record
from tests.ui.conftest import CHROMIUM_ARGS


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Written, Written]:
    """Two sessions with different releases (1.0 s, 2.5 s) to review and compare."""
    folder = tmp_path_factory.mktemp("replay")
    a = record(folder / "a.mcap", SyntheticSession(duration_s=10.0, release_s=1.0, seed=3))
    b = record(
        folder / "b.mcap",
        SyntheticSession(
            duration_s=10.0, release_s=2.5, push_s=(7.5,), seed=4, t0_ns=a.t0_ns + 10**12
        ),
    )
    return a, b
