"""The control surface in a real headless Chromium: whose pages get the station, and Disarm first.

- A page served from another local port that opens ``ws://127.0.0.1:PORT``
  (what any site the operator visits could do) gets no byte, and cannot frame
  the station's page; the station's own page works as before.
- A remote station (bound to 127.0.0.2, with a token) shows a browser nothing
  without the token; the printed URL works, and so does a reload without the
  query (the cookie).
- With a raw client flooding valid Q11 values at 500/s, the operator's Disarm
  click in the page shows DISARMED within 0.5 s, and the firmware in simavr
  reports it within 0.1 s of the station receiving the click.
"""

from __future__ import annotations

import contextlib
import http.server
import logging
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import viser

from groundstation.ui.server import served
from protocol.spec import Command, Mode
from tests.proof.flood import DisarmWatch, Flood
from tests.ui.conftest import _OPEN_CONTEXTS, CONTROLS_TIMEOUT_MS, VIEWPORT, open_page, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(420)]

log = logging.getLogger(__name__)

FOREIGN_PAGE = """<!doctype html><html><body>
<p>an ordinary site the operator visits</p>
<iframe id="frame" src="STATION/"></iframe>
<script>
window.result = {opened: false, bytes: 0, messages: 0, closed: false, error: false};
const ws = new WebSocket("WS/", ["viser-vVERSION"]);
ws.binaryType = "arraybuffer";
ws.onopen = () => { window.result.opened = true; };
ws.onmessage = (e) => { window.result.messages++; window.result.bytes += e.data.byteLength; };
ws.onerror = () => { window.result.error = true; };
ws.onclose = (e) => { window.result.closed = true; window.result.code = e.code; };
</script></body></html>"""


@contextlib.contextmanager
def foreign_site(station_url: str) -> Iterator[str]:
    """An HTTP server on another local port serving the hostile page; yields its URL."""
    page = (
        FOREIGN_PAGE.replace("STATION", station_url)
        .replace("WS", station_url.replace("http://", "ws://"))
        .replace("VERSION", viser.__version__)
        .encode()
    )

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(page)))
            self.end_headers()
            self.wfile.write(page)

        def log_message(self, *args: Any) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()


def new_page(browser: Any) -> Any:
    context = browser.new_context(viewport=VIEWPORT)
    _OPEN_CONTEXTS.append(context)
    page = context.new_page()
    page.set_default_timeout(CONTROLS_TIMEOUT_MS)
    return page


def test_a_page_from_another_origin_gets_nothing_and_the_own_page_works(browser, station):
    url = station.address.url
    guard = served(station.server).guard
    with foreign_site(url) as evil:
        page = new_page(browser)
        page.goto(evil)
        page.wait_for_function("window.result.closed || window.result.error", timeout=30_000)
        time.sleep(2.0)  # anything the station might still send
        result = page.evaluate("window.result")
        frame_urls = [f.url for f in page.frames]
        page.close()
    assert result["opened"] is False, result
    assert (result["messages"], result["bytes"]) == (0, 0), result
    assert station.server.get_clients() == {}
    assert guard.refused >= 1
    # The station's page refuses to be framed: Chromium shows its error page in the frame.
    assert not any(u.rstrip("/") == url.rstrip("/") for u in frame_urls[1:]), frame_urls
    # The station's own page: controls as before.
    own = open_page(browser, url)
    own.get_by_role("tab", name="Robot").click()
    own.get_by_role("button", name="Disarm", exact=True).wait_for()
    own.close()


def test_a_remote_station_shows_nothing_without_its_token(browser, station_factory):
    token = "br0wser-token-of-the-remote-station"
    station = station_factory(host="127.0.0.2", allow_remote=True, token=token)
    base = station.address.base_url
    page = new_page(browser)
    page.goto(base + "/")
    body = page.inner_text("body")
    assert "refused: no valid token" in body
    assert station.server.get_clients() == {}
    page.close()
    own = open_page(browser, station.address.url)  # the printed URL, with the token
    # A reload without the query: the cookie the first page set carries the token.
    own.goto(base + "/")
    own.get_by_role("button", name="Apply", exact=True).wait_for()
    own.close()


WATCH_JS = """() => {
  window.__disarm = {};
  document.addEventListener('pointerdown', () => {
    if (window.__disarm.click === undefined) window.__disarm.click = performance.now(); }, true);
  const look = () => {
    if (window.__disarm.click !== undefined &&
        document.body.innerText.includes('Mode: DISARMED')) {
      window.__disarm.shown = performance.now(); return; }
    setTimeout(look, 5);
  };
  look();
}"""


def disarm_cycle(page: Any, station: Any, flood: Flood | None) -> tuple[float, float, float]:
    """ARM, (flood,) click Disarm in the page; (shown in the page, robot, callback done) in s."""
    session = station.session
    wait_for(lambda: session.snapshot().mode == Mode.READY, 60, "READY")
    station.controller.command(Command.ARM)
    wait_for(lambda: session.snapshot().mode == Mode.ARMED, 10, "ARMED")
    watch = DisarmWatch()
    session.add_listener(watch)
    wait_for(lambda: watch.armed_seen, 5, "ARMED telemetry")
    dispatcher = served(station.server).dispatcher
    runs_before = len(dispatcher.safety_runs)
    # The page times its own click and the moment its status line says DISARMED.
    page.wait_for_function("!document.body.innerText.includes('Mode: DISARMED')")
    page.evaluate(WATCH_JS)
    if flood is not None:
        flood.start()
    time.sleep(1.0)
    page.get_by_role("button", name="Disarm", exact=True).click()
    page.wait_for_function("window.__disarm.shown !== undefined", timeout=60_000)
    shown_s = page.evaluate("(window.__disarm.shown - window.__disarm.click) / 1000")
    wait_for(lambda: watch.disarmed_s is not None, 10, "disarmed telemetry")
    session.remove_listener(watch)
    (run,) = list(dispatcher.safety_runs)[runs_before:]
    assert watch.disarmed_s is not None
    # Stood up again and re-calibrated, it is READY for the next cycle.
    station.controller.sim_reset()
    station.controller.command(Command.CALIBRATE)
    return shown_s, watch.disarmed_s - run.received_s, run.done_s - run.received_s


def test_disarm_wins_over_a_flooding_client(browser, station):
    """The operator's Disarm in the page, without and with a 500/s Q11 flood from another page.

    The issue's figures: the robot's telemetry says it disarmed within 0.1 s of
    the click reaching the station, and the page shows DISARMED within 0.5 s of
    the click, flood or not. This headless page draws its 3D view in software, a
    few frames a second under load; the status line does not wait for a frame.
    """
    page = open_page(browser, station.address.url)
    page.get_by_role("tab", name="Robot").click()
    page.get_by_role("button", name="Disarm", exact=True).wait_for()
    before = set(station.server.get_clients())
    flood = Flood(station.address.url, seconds=8.0)  # a second page, in its own process
    try:
        hostile_id = next(iter(set(station.server.get_clients()) - before))
        quiet = disarm_cycle(page, station, None)
        flooded = disarm_cycle(page, station, flood)
        rate_hz = flood.result()
    finally:
        flood.close()
    log.warning(
        "Disarm in the page, quiet / with a %.0f/s flood: DISARMED shown %.3f / %.3f s after "
        "the click; robot telemetry disarmed %.3f / %.3f s after the station got it (callback "
        "done %.1f / %.1f ms after); the flooder: %s",
        rate_hz,
        quiet[0],
        flooded[0],
        quiet[1],
        flooded[1],
        quiet[2] * 1e3,
        flooded[2] * 1e3,
        served(station.server).dispatcher.stats(hostile_id),
    )
    assert rate_hz > 450
    assert flooded[1] < 0.1, flooded
    assert quiet[0] < 0.5, quiet
    assert flooded[0] < 0.5, flooded
    page.close()
