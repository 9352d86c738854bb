"""Browser-test helpers: one Chromium per module, one station (server + sim + session) per test."""

from __future__ import annotations

import contextlib
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ARTIFACTS = Path(__file__).parent / "artifacts"
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-accelerated-2d-canvas",
]
VIEWPORT = {"width": 1400, "height": 900}
CONTROLS_TIMEOUT_MS = 120_000  # controls appear after ~4 s on a quiet machine; CI is not quiet


def wait_for(predicate: Callable[[], Any], timeout_s: float = 20.0, what: str = "condition") -> Any:
    """Poll ``predicate`` until it returns something truthy; fail with ``what``."""
    deadline = time.monotonic() + timeout_s
    last: Any = None
    while time.monotonic() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(0.1)
    pytest.fail(f"timed out after {timeout_s:g} s waiting for {what} (last: {last!r})")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def station_factory(tmp_path: Path) -> Iterator[Callable[..., Any]]:
    from groundstation.ui.run import LiveStation, StationOptions

    started: list[LiveStation] = []

    def make(**options: Any) -> LiveStation:
        options.setdefault("http_port", 0)
        options.setdefault("recordings_dir", tmp_path / "recordings")
        st = LiveStation(StationOptions(**options))
        started.append(st)
        return st

    yield make
    for st in started:
        st.close()


@pytest.fixture
def station(station_factory: Callable[..., Any]) -> Any:
    return station_factory()


_OPEN_CONTEXTS: list[Any] = []


@pytest.fixture(autouse=True)
def _close_pages() -> Iterator[None]:
    """A failed test must not leave a streaming page behind to load the next ones."""
    yield
    while _OPEN_CONTEXTS:
        with contextlib.suppress(Exception):  # the browser may be gone already
            _OPEN_CONTEXTS.pop().close()


def open_page(browser: Any, url: str, *, controls: bool = True) -> Any:
    context = browser.new_context(viewport=VIEWPORT)
    _OPEN_CONTEXTS.append(context)
    page = context.new_page()
    page.set_default_timeout(CONTROLS_TIMEOUT_MS)
    page.goto(url)
    try:
        if controls:
            page.get_by_role("button", name="Apply", exact=True).wait_for()
        else:
            page.get_by_text("Read-only view").wait_for()
    except Exception:
        screenshot(page, "open-page-failure.png")
        raise
    return page


def only_client(station: Any) -> Any:
    clients = wait_for(station.server.get_clients, 30, "the browser to connect")
    assert len(clients) == 1
    return next(iter(clients.values()))


def panel_of(station: Any) -> Any:
    client = only_client(station)
    return wait_for(lambda: station.app.panel(client.client_id), 30, "the client's controls")


def number_box(page: Any, label: str) -> Any:
    """The number input of a labelled slider or number widget (the one in its row)."""
    lab = page.locator("label").filter(has_text=re.compile(f"^{re.escape(label)}$")).first
    return lab.locator("xpath=ancestor::div[.//input][1]").locator("input").last


def uplot_state(page: Any, uuid: str) -> dict[str, Any]:
    return page.evaluate(
        """(id) => {
            const u = window.__viserTestpoints.uplots[id];
            if (!u) return null;
            const d = u.chart.data;
            return {createCount: u.createCount, n: d[0].length,
                    last: d.map(s => s[s.length - 1]), series: d.length,
                    ys: d.slice(1).map(s => Array.from(s))};
        }""",
        uuid,
    )


def screenshot(page: Any, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    page.screenshot(path=str(path))
    return path
