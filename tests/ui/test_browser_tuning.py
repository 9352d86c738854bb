"""The Tune panel in a real headless Chromium: previews after a fast drag, values as typed.

One station per test (web server, the firmware ELF in simavr, the session), as
in ``test_browser.py``.
"""

from __future__ import annotations

import time

import pytest

from groundstation.design.lqr import design_lqr
from groundstation.design.robot_design import robot_model
from groundstation.robot import load_robot
from tests.ui.conftest import open_page, panel_of, screenshot, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(420)]


def slider_thumb(page, label):
    """The thumb of a labelled slider (sliders are not reachable by their label)."""
    lab = page.locator("label", has_text=label).first
    return page.locator(f"[id='{lab.get_attribute('for')}'] [role=slider]")


def settled(read, quiet_s=1.0, timeout_s=30.0):
    """``read()`` once it has not changed for ``quiet_s``."""
    deadline = time.monotonic() + timeout_s
    last, since = read(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.1)
        now = read()
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return now
    pytest.fail(f"still changing after {timeout_s:g} s (last {last!r})")


def test_after_a_fast_drag_the_preview_shows_k_of_the_last_value(browser, station):
    page = open_page(browser, station.address.url)
    panel = panel_of(station)
    designer = station.app._designer
    wait_for(lambda: "**K1** = " in panel.preview.content, 30, "the first preview")
    start = panel.q11.good
    before = designer.designs
    thumb = slider_thumb(page, "Q11")
    thumb.focus()
    presses = 80
    for _ in range(presses):  # as fast as the page takes keys: a drag of 80 steps
        page.keyboard.press("ArrowRight")
    q11 = settled(lambda: panel.q11.good)
    assert q11 == pytest.approx(start + presses * 10.0)
    # The simulated robot's own (wheeled) model, as the station designs for it.
    model = robot_model(load_robot(), 2, "wheeled")
    want = design_lqr((q11, panel.q22.good), panel.r.good, model=model).gains
    k1, k2 = f"{want['k_phi']:.4f}", f"{want['k_phidot']:.4f}"
    wait_for(
        lambda: f"**K1** = {k1}, **K2** = {k2}" in panel.preview.content, 30, "the server preview"
    )
    # And the page shows it (markdown: **K1** = 47.1234 renders as "K1 = 47.1234").
    page.get_by_text(f"= {k1}").first.wait_for(timeout=30_000)
    page.get_by_text(f"= {k2}").first.wait_for(timeout=30_000)
    designs = designer.designs - before
    screenshot(page, "fast-drag-preview.png")
    # Stale values were dropped, not designed one after another.
    assert 1 <= designs <= presses
