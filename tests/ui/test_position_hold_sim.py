"""Issue 9 end to end without a browser: the panel's mode switch on the real session and firmware.

The station (web server, the firmware ELF in simavr, the session) with one raw
websocket client as the "page": it sends what a page sends (a dropdown value, a
button click), also values no widget offers, and the test reads what the robot
echoed (``session.params_state().applied``) and what the panel shows.
"""

from __future__ import annotations

import time

import pytest

from groundstation.design.lqr import POSITION_HOLD_STIFF_WEIGHTS, POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.design.robot_design import design_for_robot, robot_model
from groundstation.robot import load_robot
from groundstation.ui.control_mode import MODE_LABELS, mode_of
from groundstation.ui.plots import MAX_POINTS
from protocol.spec import Command, Mode
from tests.ui.conftest import panel_of, wait_for
from tests.ui.rawclient import RawClient

pytestmark = [pytest.mark.sim, pytest.mark.timeout(180)]


def wheeled_gains(weights: tuple[float, ...]) -> dict[str, float]:
    """``weights``' gains (R = 3) on the default robot's wheeled model, as the station's."""
    robot = load_robot()
    return design_lqr(weights, 3.0, model=robot_model(robot, len(weights), "wheeled")).gains


@pytest.fixture
def raw(station):
    """One raw websocket client: the "page"."""
    client = RawClient(station.address.url)
    yield client
    client.close()


def ready(station):
    """The raw client's panel and the session, once the robot is READY after calibration."""
    panel = panel_of(station)
    session = station.session
    wait_for(lambda: session.snapshot().mode == Mode.READY, 60, "READY after calibration")
    return panel, session


def test_switching_to_position_hold_while_armed_and_back(station, raw):
    panel, session = ready(station)
    station.controller.command(Command.ARM)
    wait_for(lambda: session.snapshot().mode == Mode.ARMED, 10, "ARMED")
    wait_for(lambda: "Paper (2-state)" in panel.robot_mode.content, 10, "the paper mode shown")
    switch = panel.mode_switch._impl.uuid

    # A value the dropdown does not offer: refused on the server, visibly.
    raw.send_update(switch, "Turbo (9-state)")
    wait_for(lambda: "is not one of" in panel.notice.content, 10, "the junk mode refused")
    assert panel.control == "paper"
    assert panel.mode_switch.value == MODE_LABELS["paper"]

    raw.send_update(switch, MODE_LABELS["position_hold"])
    # The expert preview is the last thing the switch updates.
    wait_for(lambda: "**K_x** = " in panel.k_preview.content, 10, "position hold chosen")
    assert panel.control == "position_hold"
    assert panel.q_x.handle.visible and panel.k_x.handle.visible
    assert "**K_x** = " in panel.preview.content
    assert mode_of(session.params_state().applied) == "paper"  # nothing sent yet

    raw.click(panel.apply._impl.uuid)
    applied = wait_for(
        lambda: (a := session.params_state().applied) and a.k_x != 0.0 and a,
        15,
        "the robot's PARAM_ACK with k_x",
    )
    want = wheeled_gains(POSITION_HOLD_WEIGHTS)
    for name in ("k_x", "k_xdot", "k_phi", "k_phidot"):
        assert getattr(applied, name) == pytest.approx(want[name], rel=1e-6)
    assert (applied.q_x, applied.q_xdot) == pytest.approx(POSITION_HOLD_WEIGHTS[:2])
    wait_for(lambda: "Position hold (4-state)" in panel.robot_mode.content, 10, "the mode shown")
    wait_for(lambda: "**control:** 4-state" in station.app.status_md.content, 10, "status")
    events = [text for _, _, text in station.model.status().events]
    assert any("-> Position hold (4-state) while ARMED" in t for t in events)

    # Bumpless enough to keep balancing: still ARMED two seconds later, upright.
    time.sleep(2.0)
    snap = session.snapshot()
    assert snap.mode == Mode.ARMED
    assert abs(snap.telemetry.kf_angle_deg) < 10.0

    # The nudge (issue 9's stretch): the field's value is checked on the server, the
    # button moves the setpoint 5 cm forward on the robot, the plot draws it.
    wait_for(lambda: not panel.nudge_forward.disabled, 10, "the nudge buttons enabled")
    raw.send_update(panel.nudge_cm.handle._impl.uuid, 50.0)
    wait_for(lambda: "Nudge (cm) = 50" in panel.nudge_notice.content, 10, "50 cm refused")
    assert panel.nudge_cm.good == 5.0
    raw.click(panel.nudge_forward._impl.uuid)
    wait_for(lambda: "NUDGE +5.0 cm: OK" in panel.command_text.content, 10, "the nudge ack")
    hold = session.position_hold()
    assert hold.active and hold.setpoint_m == pytest.approx(0.05)
    assert hold.origin_m is not None
    setpoint = station.controller.setpoint_m()
    assert setpoint == pytest.approx(hold.origin_m + 0.05)
    wait_for(lambda: "holding x = " in panel.nudge_text.content, 10, "the setpoint shown")

    # The position plot has the encoder x, x_dot, the setpoint and the true x, decimated.
    def setpoint_drawn() -> bool:
        line = station.app.plots.handles["x"].data[3]
        return bool(len(line) > 2 and abs(line[-1] - setpoint) < 1e-9)

    wait_for(setpoint_drawn, 10, "the setpoint line")
    data = station.app.plots.handles["x"].data
    assert len(data) == 5
    assert 2 < len(data[0]) <= MAX_POINTS
    assert any(v != 0.0 for v in data[4])  # the plant moved

    # Back to the paper: every position field goes to 0 on the robot.
    raw.send_update(switch, MODE_LABELS["paper"])
    wait_for(lambda: "**K1** = " in panel.k_preview.content, 10, "paper chosen")
    assert panel.control == "paper"
    assert not panel.q_x.handle.visible
    raw.click(panel.apply._impl.uuid)
    back = wait_for(
        lambda: (a := session.params_state().applied) and a.k_x == 0.0 and a,
        15,
        "the 2-state ack",
    )
    assert (back.k_xdot, back.q_x, back.q_xdot) == (0.0, 0.0, 0.0)
    assert back.k_phi == pytest.approx(design_for_robot(load_robot(), states=2).K[0], rel=1e-6)
    wait_for(lambda: "Paper (2-state)" in panel.robot_mode.content, 10, "paper shown again")
    assert session.snapshot().mode == Mode.ARMED
    # No position hold: the buttons go grey, and a click (a raw client ignores that)
    # is refused by the station with the reason.
    wait_for(lambda: panel.nudge_forward.disabled, 10, "the nudge buttons disabled")
    assert "runs the paper's 2-state law" in panel.nudge_text.content
    raw.click(panel.nudge_back._impl.uuid)
    wait_for(
        lambda: (
            "station refused: NUDGE needs position hold while ARMED" in panel.command_text.content
        ),
        10,
        "the nudge refused",
    )
    assert station.controller.setpoint_m() is None


def test_the_presets_set_the_design_and_apply_sends_it(station, raw):
    panel, session = ready(station)
    # In the paper's mode the presets are hidden; a client clicking one anyway is told.
    preset = panel.preset._impl.uuid
    assert not panel.preset.visible
    raw.send_update(preset, "stiff")
    wait_for(lambda: "presets are for position hold" in panel.notice.content, 10, "refused")
    assert panel.q11.good == 1650.0  # nothing moved

    raw.send_update(panel.mode_switch._impl.uuid, MODE_LABELS["position_hold"])
    wait_for(lambda: panel.preset.visible, 10, "the presets shown")
    raw.send_update(preset, "turbo")  # no such button
    wait_for(lambda: "preset 'turbo' is not one of" in panel.notice.content, 10, "junk")
    raw.send_update(preset, "stiff")
    stiff = wheeled_gains(POSITION_HOLD_STIFF_WEIGHTS)
    wait_for(lambda: f"{stiff['k_x']:.4f}" in panel.preview.content, 10, "the stiff preview")
    assert (panel.q_x.good, panel.q_xdot.good) == POSITION_HOLD_STIFF_WEIGHTS[:2]
    assert panel.q_x.handle.value == POSITION_HOLD_STIFF_WEIGHTS[0]  # the page shows it
    assert mode_of(session.params_state().applied) == "paper"  # a preset sends nothing

    raw.click(panel.apply._impl.uuid)
    applied = wait_for(
        lambda: (a := session.params_state().applied) and a.k_x != 0.0 and a,
        15,
        "the robot's PARAM_ACK with the stiff gains",
    )
    for name in ("k_x", "k_xdot", "k_phi", "k_phidot"):
        assert getattr(applied, name) == pytest.approx(stiff[name], rel=1e-6)
    assert (applied.q_x, applied.q_xdot, applied.r) == pytest.approx(
        (*POSITION_HOLD_STIFF_WEIGHTS[:2], 3.0)
    )

    raw.send_update(preset, "gentle")
    gentle = wheeled_gains(POSITION_HOLD_WEIGHTS)
    wait_for(lambda: f"{gentle['k_x']:.4f}" in panel.preview.content, 10, "the gentle preview")
    assert (panel.q_x.good, panel.q_xdot.good) == POSITION_HOLD_WEIGHTS[:2]
