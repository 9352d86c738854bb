"""A full disk while recording, as the operator sees it in Chromium.

The live station (simulated robot, session, recorder, UI) records, started
from the page, into a small tmpfs that fills up; the page must show "Recording failed: <reason>;
salvage with: groundstation salvage <file>" within 2 s of the recorder's
error, Stop and Download must name only files that exist, and Start must
begin a new recording in another directory typed into the Record tab.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import pytest

from groundstation.record import open_recording, salvage
from tests.record.helpers import tmpfs
from tests.ui.conftest import _OPEN_CONTEXTS, VIEWPORT, number_box, panel_of, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(900)]

PAGE_LOAD_TIMEOUT_MS = 400_000
"""The controls took 142 s to appear on this 2-core VM at a load average of 17."""


def open_page(browser: Any, url: str) -> Any:
    """The page with its controls (``conftest.open_page``, with room for a loaded machine)."""
    context = browser.new_context(viewport=VIEWPORT)
    _OPEN_CONTEXTS.append(context)
    page = context.new_page()
    page.set_default_timeout(PAGE_LOAD_TIMEOUT_MS)
    page.goto(url)
    page.get_by_role("button", name="Apply", exact=True).wait_for(timeout=PAGE_LOAD_TIMEOUT_MS)
    return page


def click(page: Any, name: str) -> None:
    page.get_by_role("button", name=name, exact=True).click()


def paragraph(page: Any, text: str) -> Any:
    return page.locator("p", has_text=text).first


def test_a_full_disk_shows_on_the_page_and_a_new_recording_starts_elsewhere(
    browser: Any, station_factory: Any, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.ERROR, logger="groundstation.record")
    with tmpfs(tmp_path / "small", "256k") as small:
        station = station_factory(recordings_dir=small)
        page = open_page(browser, station.address.url)
        panel = panel_of(station)
        page.get_by_role("tab", name="Record").click()
        assert panel.rec_dir.value == str(small)  # the tab says where it records
        click(page, "Start recording")
        paragraph(page, "recording to").wait_for(timeout=10_000)
        failures = wait_for(
            lambda: [r for r in caplog.records if "recording failed" in r.getMessage()],
            120,
            "the recorder to meet the full disk",
        )
        failed = paragraph(page, "Recording failed:")
        failed.wait_for(timeout=10_000)
        shown_after_s = time.time() - failures[0].created
        assert shown_after_s <= 2.0, f"the page showed it {shown_after_s:.2f} s after the error"
        print(f"\nthe page showed the failure {shown_after_s:.2f} s after the error")  # noqa: T201
        parts = list(small.glob("*.mcap.part"))
        assert len(parts) == 1
        text = failed.inner_text()
        assert "No space left on device (ENOSPC)" in text
        assert f"salvage with: groundstation salvage {parts[0]}" in text
        assert len(failures) == 1  # said once
        # Nothing is running: Stop says so, Download offers no file that does not exist.
        click(page, "Stop recording")
        paragraph(page, "not recording").wait_for(timeout=10_000)
        click(page, "Download last file")
        paragraph(page, "no finished recording yet").wait_for(timeout=10_000)
        # A new recording, elsewhere.
        elsewhere = tmp_path / "elsewhere"
        box = number_box(page, "Directory")
        box.fill(str(elsewhere))
        box.press("Enter")
        wait_for(lambda: panel.rec_dir.value == str(elsewhere), 10, "the directory to reach us")
        click(page, "Start recording")
        paragraph(page, "recording to").wait_for(timeout=10_000)
        wait_for(lambda: list(elsewhere.glob("*.mcap.part")), 10, "the new .part")
        assert "Recording failed" not in page.locator("body").inner_text()
        time.sleep(1.5)
        click(page, "Stop recording")
        paragraph(page, "finished").wait_for(timeout=20_000)
        finished = station.recording.last_file()
        assert finished is not None
        assert finished.parent == elsewhere
        assert finished.exists()
        assert str(finished) in paragraph(page, "finished").inner_text()
        with page.expect_download() as info:
            click(page, "Download last file")
        downloaded = tmp_path / "downloaded.mcap"
        info.value.save_as(downloaded)
        assert downloaded.read_bytes() == finished.read_bytes()
        # What the full disk kept is salvageable onto a disk with room.
        report = salvage(parts[0], tmp_path / "saved.mcap", remove_part=False)
        assert report.messages > 1000
        station.close()
    with open_recording(finished) as recording:
        assert recording.complete
        assert recording.topics["/telemetry"].count > 300
