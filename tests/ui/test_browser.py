"""The live UI in a real headless Chromium, against the real session and the simulated robot.

Each test starts its own station (web server on a free port, the firmware ELF in
simavr, the session) and drives the page like a user: clicks, typed values, and
raw GUI messages sent through the page's own websocket (viser's client API), the
way a modified client could send them past the widgets' min/max.
"""

from __future__ import annotations

import math
import os
import shutil
import struct
import time
from pathlib import Path

import pytest

from groundstation.design.lqr import design_lqr
from groundstation.design.robot_design import robot_model
from groundstation.record.reader import open_recording
from groundstation.robot import load_robot
from groundstation.ui.plots import MAX_POINTS
from protocol.messages import params_hash
from protocol.spec import Command, Mode
from tests.ui.conftest import (
    number_box,
    only_client,
    open_page,
    panel_of,
    screenshot,
    uplot_state,
    wait_for,
)
from tests.ui.rawclient import RawClient

pytestmark = [pytest.mark.browser, pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(420)]

ASSETS = Path(__file__).parents[2] / "groundstation" / "ui" / "assets"


def mode_of(station):
    return station.session.snapshot().mode


def send_raw_update(page, uuid, value):
    """What a modified client can send: a GUI update for ``uuid`` with any value."""
    page.evaluate(
        "([id, v]) => window.__viserMutable.sendMessage("
        "{type: 'GuiUpdateMessage', uuid: id, updates: {value: v}})",
        [uuid, value],
    )


def click(page, name):
    page.get_by_role("button", name=name, exact=True).click()


def test_page_loads_with_the_robot_and_plots_update_in_place(browser, station):
    page = open_page(browser, station.address.url)
    names = wait_for(
        lambda: (
            page.evaluate("Object.keys(window.__viserSceneTree.getState())")
            if page.evaluate("!!window.__viserSceneTree")
            else None
        ),
        30,
        "the scene tree",
    )
    for node in (
        "/robot/body/shell",
        "/robot/wheel_left/tire",
        "/robot/wheel_right/spoke",
        "/ghost/body/shell",
        "/ground/grid",
    ):
        assert node in names

    # The body is posed by the Kalman angle: rotation about +Y by -phi.
    def body_pitch_deg():
        pose = page.evaluate("window.__viserMutable.nodePoseData['/robot/body']")
        if not pose:
            return None
        w, _, y, _ = pose["wxyz"]
        return -math.degrees(2 * math.atan2(y, w))

    wait_for(lambda: body_pitch_deg() is not None, 30, "the robot's pose")
    kf = station.session.snapshot().telemetry.kf_angle_deg
    assert body_pitch_deg() == pytest.approx(kf, abs=1.0)  # the sim holds it near 5 deg

    uuid = station.app.plots.handles["tilt"]._impl.uuid
    first = wait_for(lambda: (s := uplot_state(page, uuid)) and s["n"] > 50 and s, 30, "tilt data")
    t0 = time.monotonic()
    updates0 = station.app.plots.updates
    time.sleep(3.0)
    later = uplot_state(page, uuid)
    rate_hz = (station.app.plots.updates - updates0) / (time.monotonic() - t0)
    assert first["createCount"] == later["createCount"] == 1  # updated in place, not re-created
    assert later["ys"] != first["ys"]  # new data arrived
    assert later["series"] == 4  # t, accel, Kalman, truth
    assert 2 < later["n"] <= MAX_POINTS  # decimated to the plot's pixel width
    # Server side: the governor keeps >= 2 Hz and aims at 25 Hz; software rendering
    # here may hold it lower, which is the point of the rate adaptation.
    assert rate_hz >= 1.5  # the 2 Hz floor, counted over 3 s of a jittery tick
    screenshot(page, "live-view.png")
    page.close()


def test_a_page_that_falls_behind_slows_the_plots_down(browser, station):
    """The page reports its own main-thread lag; the server backs off, then recovers."""
    page = open_page(browser, station.address.url)
    client = only_client(station)
    first = wait_for(
        lambda: station.app.health.reports().get(client.client_id), 30, "the page's first report"
    )
    assert not first.hidden and first.fps >= 0.0
    # A page whose main thread is blocked 400 ms of every 420 (a saturated laptop).
    page.evaluate(
        "window.__busy = setInterval(() => {"
        " const t = performance.now(); while (performance.now() - t < 400) {} }, 20)"
    )
    wait_for(lambda: station.app.health.lag_s(time.monotonic()) > 0.25, 30, "the lag report")
    slowed = wait_for(
        lambda: (r := station.app.governor.rate_hz) <= 3.0 and r, 30, "the plot rate backing off"
    )
    assert slowed >= 2.0  # down to the floor, never below it
    page.evaluate("clearInterval(window.__busy)")
    # Back up: to the maximum on a quiet machine; a loaded one may keep the page late.
    wait_for(lambda: station.app.governor.rate_hz > 8.0, 60, "the plot rate recovering")
    page.close()


def test_tuning_applies_on_the_firmware_and_refuses_bad_values(browser, station):
    page = open_page(browser, station.address.url)
    mine = panel_of(station)
    # A second client: it sees the same state, and it tries to reach the page's controls.
    other = RawClient(station.address.url)
    before = wait_for(lambda: station.session.params_state().applied, 20, "the robot's parameters")

    # 1. A value typed past the slider's max is refused on the server, visibly.
    box = number_box(page, "Q11")
    box.fill("99999")
    box.press("Tab")
    page.get_by_text("Q11 = 99999 is outside 0..10000").wait_for()
    assert wait_for(lambda: mine.q11.handle.value == before.q_phi, 10, "the slider snapping back")

    # 2. The same as a raw GUI message (no widget involved), and a NaN.
    send_raw_update(page, mine.r.handle._impl.uuid, -5.0)
    wait_for(lambda: "R = -5 is outside 0.01..100" in mine.notice.content, 60, "R refused")
    page.get_by_text("R = -5 is outside 0.01..100").wait_for()
    send_raw_update(page, mine.q22.handle._impl.uuid, float("nan"))
    wait_for(lambda: "Q22: nan is not finite" in mine.notice.content, 60, "NaN refused")
    page.get_by_text("Q22: nan is not finite").wait_for()
    assert (mine.r.handle.value, mine.q22.handle.value) == (before.r, before.q_phidot)
    # Another client cannot reach this client's controls at all.
    other.send_update(mine.q11.handle._impl.uuid, 1.0)
    time.sleep(0.5)
    assert mine.q11.handle.value == before.q_phi
    assert station.session.params_state().applied == before  # nothing was sent

    # 3. Unstable expert gains: refused with the design's reason, nothing sent.
    page.get_by_text("Expert: K gains").click()
    k1 = number_box(page, "K1")
    k1.fill("1")
    k1.press("Tab")
    k2 = number_box(page, "K2")
    k2.fill("1")
    k2.press("Tab")
    wait_for(lambda: mine.k2.good == 1.0, 10, "K2 = 1 on the server")
    click(page, "Apply K")
    page.get_by_text("not asymptotically stable", exact=False).first.wait_for()
    assert station.session.params_state().applied == before

    # 4. Q11/Q22/R typed into the boxes, Apply: the paper's Table 2 row 2 designed for the
    # simulated robot's own (wheeled) model; the paper's cart gives 47.1937, 6.6090.
    k1_want, k2_want = design_lqr(
        (1700.0, 30.0), 1.0, model=robot_model(load_robot(), 2, "wheeled")
    ).K
    k1_text = f"K1 = {k1_want:.4f}"
    for label, value in (("Q11", "1700"), ("Q22", "30"), ("R", "1")):
        b = number_box(page, label)
        b.fill(value)
        b.press("Tab")
    wait_for(
        lambda: (mine.q11.good, mine.q22.good, mine.r.good) == (1700.0, 30.0, 1.0),
        10,
        "the new weights on the server",
    )
    page.get_by_text(k1_text).wait_for()  # the preview before anything is sent
    click(page, "Apply")
    applied = wait_for(
        lambda: (a := station.session.params_state().applied) and a.q_phi == 1700.0 and a,
        10,
        "the PARAM_ACK",
    )
    assert applied.k_phi == pytest.approx(k1_want, abs=1e-3)
    assert applied.k_phidot == pytest.approx(k2_want, abs=1e-3)
    # The ack is shown, in both tabs.
    page.get_by_text(f"robot echoed {k1_text}").wait_for()
    other.wait_text(f"robot echoed {k1_text}")
    # The robot's own heartbeat (HELLO, once a second) carries the hash of what it runs.
    want = params_hash(applied)
    wait_for(
        lambda: station.session.snapshot().hello.param_hash == want, 5, "HELLO with the new hash"
    )
    screenshot(page, "tuning.png")
    page.close()
    other.close()


def test_position_hold_chosen_in_the_page_reaches_the_robot(browser, station):
    """Issue 9: the mode switch, Apply, the robot's echoed k_x, and the position plot."""
    page = open_page(browser, station.address.url)
    panel = panel_of(station)
    before = wait_for(lambda: station.session.params_state().applied, 20, "the robot's parameters")
    assert before.k_x == 0.0
    page.get_by_role("combobox", name="Control").click()
    page.get_by_role("option", name="Position hold (4-state)").click()
    wait_for(lambda: panel.control == "position_hold", 20, "position hold on the server")
    page.get_by_text("Q_xdot", exact=True).wait_for()  # the extra weights appear
    click(page, "Apply")
    applied = wait_for(
        lambda: (a := station.session.params_state().applied) and a.k_x != 0.0 and a,
        20,
        "the PARAM_ACK with k_x",
    )
    assert applied.k_xdot != 0.0 and applied.q_x > 0.0
    page.get_by_text("runs Position hold (4-state)", exact=False).first.wait_for()
    uuid = station.app.plots.handles["x"]._impl.uuid
    s = wait_for(lambda: (s := uplot_state(page, uuid)) and s["n"] > 2 and s, 30, "x data")
    assert s["series"] == 5  # t, x, x_dot, setpoint, true x
    assert s["n"] <= MAX_POINTS
    assert all(math.isfinite(v) for ys in s["ys"] for v in ys)
    screenshot(page, "position-hold.png")
    page.close()


def test_commands_follow_the_rules_and_a_push_moves_the_tilt_plot(browser, station):
    page = open_page(browser, station.address.url)
    panel = panel_of(station)
    wait_for(lambda: mode_of(station) == Mode.READY, 30, "READY after the boot calibration")
    page.get_by_role("tab", name="Robot").click()
    click(page, "Disarm")
    wait_for(lambda: mode_of(station) == Mode.DISARMED, 10, "DISARMED")
    # ARM outside READY: refused by the station, with the reason on the page.
    click(page, "Arm")
    # beside the button (the page's Log says it too, as every operator action)
    page.get_by_text(
        "station refused: ARM needs READY (robot is DISARMED); calibrate first", exact=True
    ).wait_for()
    assert mode_of(station) == Mode.DISARMED
    click(page, "Calibrate")
    wait_for(lambda: mode_of(station) == Mode.READY, 15, "READY after calibration")
    click(page, "Arm")
    wait_for(lambda: mode_of(station) == Mode.ARMED, 10, "ARMED")
    page.get_by_text("ARM: OK", exact=False).wait_for()

    uuid = station.app.plots.handles["tilt"]._impl.uuid

    def kalman_range_last_s():
        s = uplot_state(page, uuid)
        if not s:
            return None
        kf = s["ys"][1]
        # The last 3 s: the push stays in view while a loaded page updates slowly.
        tail = kf[-max(2, (3 * len(kf)) // 10) :]
        return max(tail) - min(tail)

    # The plot's last 3 s must not hold the release from the arm window (up
    # to 5 deg of recovery): wait for the balanced robot before the push.
    (calm,) = wait_for(
        lambda: (r := kalman_range_last_s()) is not None and r < 1.0 and (r,),
        30,
        "the robot settled after ARM",
    )
    box = number_box(page, "Push (rad/s)")
    box.fill("2")
    box.press("Tab")
    wait_for(lambda: panel.push_size.good == 2.0, 20, "push size 2 on the server")
    click(page, "Push")
    moved = wait_for(
        lambda: (r := kalman_range_last_s()) is not None and r > calm + 2.0 and r,
        10,
        "the tilt plot to move after the push",
    )
    # A 2 rad/s push tilts the balancing robot by ~4 deg (measured in the page: 4.1).
    assert moved > 2.0
    screenshot(page, "push.png")
    click(page, "Disarm")
    wait_for(lambda: mode_of(station) in (Mode.DISARMED, Mode.FAULT), 10, "disarmed")
    page.close()


def test_recording_creates_a_file_that_reads_back(browser, station, tmp_path):
    page = open_page(browser, station.address.url)
    panel_of(station)
    page.get_by_role("tab", name="Record").click()
    click(page, "Start recording")
    page.get_by_text("recording to", exact=False).wait_for()
    time.sleep(2.5)
    click(page, "Stop recording")
    page.get_by_text("finished", exact=False).wait_for()
    path = station.recording.last_file()
    assert path is not None
    assert path.exists()
    assert path.parent == tmp_path / "recordings"
    rec = open_recording(path)
    try:
        assert rec.complete
        assert rec.topics["/telemetry"].count > 500  # 2.5 s at 500 Hz
        first = next(rec.messages(["/telemetry"]))
        assert first.data is not None
        assert {"acc_angle_deg", "kf_angle_deg", "u", "J", "mode"} <= set(first.data)
    finally:
        rec.close()
    with page.expect_download() as info:
        click(page, "Download last file")
    downloaded = tmp_path / "downloaded.mcap"
    info.value.save_as(downloaded)
    assert downloaded.read_bytes() == path.read_bytes()
    screenshot(page, "recording.png")
    page.close()


def test_read_only_station_serves_no_control_even_to_raw_messages(browser, station_factory):
    station = station_factory(read_only=True)
    page = open_page(browser, station.address.url, controls=False)
    wait_for(station.server.get_clients, 30, "the client")
    for name in ("Apply", "Arm", "Disarm", "Start recording", "Push"):
        assert page.get_by_role("button", name=name, exact=True).count() == 0
    before = station.session.snapshot()
    # Whatever ids the page holds (plots, text, panels), updates to them change nothing.
    ids = page.evaluate("Array.from(document.querySelectorAll('[id]')).map(e => e.id)")
    ids += [h._impl.uuid for h in station.app.plots.handles.values()]
    raw = RawClient(station.address.url)
    ids += [m["uuid"] for m in raw.find(lambda m: "uuid" in m)]
    for uuid in set(ids):
        send_raw_update(page, uuid, 1e9)
        raw.send_update(uuid, True)  # also as a button click
    time.sleep(1.0)
    raw.close()
    after = station.session.snapshot()
    assert after.params.applied == before.params.applied
    assert after.params.pending is None
    assert after.mode == before.mode
    assert station.app.controller is None
    screenshot(page, "read-only.png")
    page.close()


def test_live_view_screenshot_is_kept_for_the_readme(browser, station):
    """The README's picture: the live view while the simulated robot balances.

    The test run leaves it in the test artifacts; with ``UPDATE_README_SCREENSHOT=1``
    it also replaces the tracked ``groundstation/ui/assets/live-view.png`` (a plain test
    run must not dirty the tree).
    """
    page = open_page(browser, station.address.url)
    panel_of(station)
    wait_for(lambda: mode_of(station) == Mode.READY, 30, "READY")
    station.controller.command(Command.ARM)
    wait_for(lambda: mode_of(station) == Mode.ARMED, 10, "ARMED")
    time.sleep(3.0)
    shot = screenshot(page, "live-view-armed.png")
    png = shot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])  # IHDR
    assert (width, height) == (page.viewport_size["width"], page.viewport_size["height"])
    assert len(png) > 20_000  # plots, the 3D view and the panel drawn, not a blank page
    if os.environ.get("UPDATE_README_SCREENSHOT") == "1":
        ASSETS.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shot, ASSETS / "live-view.png")
    page.close()
