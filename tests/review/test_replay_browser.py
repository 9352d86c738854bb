"""The replay page in a real headless Chromium: one review server per test (one test)."""

from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path

import numpy as np
import pytest

from groundstation.review import open_review
from groundstation.ui.plots import MAX_POINTS
from groundstation.ui.review.run import ReviewStation
from tests.ui.conftest import number_box, uplot_state, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.timeout(240)]

TIMEOUT_MS = 60_000


@pytest.fixture
def station(pair):
    a, b = pair
    with ReviewStation(a.path, compare=b.path, http_port=0) as st:
        yield st


def open_page(browser, url):
    page = browser.new_page(viewport={"width": 1400, "height": 900}, accept_downloads=True)
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(url)
    page.get_by_role("button", name="Play", exact=True).wait_for()
    return page


def body_pitch_deg(page):
    pose = page.evaluate(
        "window.__viserMutable && window.__viserMutable.nodePoseData['/robot/body']"
    )
    if not pose:
        return None
    w, _, y, _ = pose["wxyz"]
    return -math.degrees(2 * math.atan2(y, w))


def test_page_loads_and_the_slider_moves_the_pose_and_plots(browser, station, pair):
    a, _ = pair
    app = station.app
    page = open_page(browser, station.address.url)
    names = wait_for(
        lambda: page.evaluate(
            "window.__viserSceneTree && Object.keys(window.__viserSceneTree.getState())"
        ),
        60,
        "the scene tree",
    )
    assert "/robot/body/shell" in names and "/ghost/body/shell" in names
    # The whole-session charts are filled from the overview attachment at start.
    assert app.overview_plots.text.content.startswith("Whole session")
    assert "rebuilt" not in app.overview_plots.text.content
    # It opens at the first release (1.0 s): the robot leans 5 deg there.
    assert app.t_s == pytest.approx(1.0)
    uuid = app.plots.handles["tilt"]._impl.uuid
    first = wait_for(lambda: (s := uplot_state(page, uuid)) and s["n"] > 10 and s, 60, "tilt data")
    assert first["series"] == 5  # x, accel, Kalman, true, compare

    box = number_box(page, "Time (s)")
    box.fill("5")
    box.press("Tab")
    wait_for(lambda: app.t_s == pytest.approx(5.0), 60, "the server to take the new time")
    i = int(np.argmin(np.abs(a.t_s - 5.0)))
    wait_for(
        lambda: (p := body_pitch_deg(page)) is not None and abs(p - a.kf_angle_deg[i]) < 1e-3,
        60,
        "the pose at 5 s",
    )
    later = wait_for(
        lambda: (s := uplot_state(page, uuid)) and s["ys"] != first["ys"] and s,
        60,
        "the plots at 5 s",
    )
    assert later["createCount"] == first["createCount"] == 1  # updated in place
    assert 2 < later["n"] <= MAX_POINTS
    # The chart holds the 10 s around 5 s (x in s from t), decimated from the written frames.
    x = np.array(
        page.evaluate(f"Array.from(window.__viserTestpoints.uplots['{uuid}'].chart.data[0])")
    )
    assert x.min() == pytest.approx(-5.0, abs=0.01) and x.max() == pytest.approx(5.0, abs=0.01)
    kalman = np.array(later["ys"][1])
    sel = (a.t_s >= 0.0) & (a.t_s < 10.0)
    assert kalman.min() == pytest.approx(a.kf_angle_deg[sel].min())
    assert kalman.max() == pytest.approx(a.kf_angle_deg[sel].max())
    # The compare file (released 1.5 s later) is drawn on the same time base.
    with open_review(pair[1].path) as b:
        shifted = b.window(0.0 + 1.5, 10.0 + 1.5)
    compare = np.array(later["ys"][3])
    assert np.nanmax(compare) == pytest.approx(shifted.col("kf_angle_deg").max(), abs=0.05)

    # Play, pause, next event, export, what-if (one page: a server start costs seconds).
    page.get_by_role("button", name="Play", exact=True).click()
    wait_for(lambda: app.t_s > 6.6, 60, "playback to move the time")
    page.get_by_role("button", name="Pause", exact=True).click()
    wait_for(lambda: not app.playing, 60, "pause")
    paused = app.t_s
    time.sleep(0.5)
    assert app.t_s == paused

    box.fill("2.0")
    box.press("Tab")
    wait_for(lambda: app.t_s == pytest.approx(2.0), 60, "the server to take 2.0 s")
    page.get_by_role("button", name="Next event", exact=True).click()
    nxt = min(e.t_s for e in app.events if e.t_s > 2.0 + 1e-6)
    assert nxt == pytest.approx(2.5)  # the synthetic session's new gains
    wait_for(lambda: app.t_s == pytest.approx(nxt), 60, "the next event")

    page.get_by_text("Export", exact=True).click()
    wait_for(lambda: app.window is not None, 60, "the window data")
    page.get_by_role("button", name="Use the plot window", exact=True).click()
    wait_for(lambda: app.ex_from.value == pytest.approx(max(0.0, app.t_s - 5.0)), 60, "range")
    with page.expect_download() as info:
        page.get_by_role("button", name="Download CSV (telemetry)", exact=True).click()
    rows = list(csv.DictReader(io.StringIO(Path(info.value.path()).read_text())))
    lo, hi = app.ex_from.value, app.ex_to.value
    sel = (a.t_s >= lo) & (a.t_s < hi)
    assert len(rows) == int(sel.sum()) > 0
    assert [float(r["kf_angle_deg"]) for r in rows] == list(a.kf_angle_deg[sel])
    with page.expect_download() as info:
        page.get_by_role("button", name="Download PNG", exact=True).click()
    assert info.value.suggested_filename.endswith(".png")
    assert Path(info.value.path()).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    page.get_by_text("Kalman what-if", exact=True).click()
    page.get_by_role("button", name="Run what-if", exact=True).click()
    wait_for(lambda: app.whatif_result is not None, 60, "the what-if")
    assert "NIS mean" in app.wi_md.content
    page.close()
