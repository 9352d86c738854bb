"""Issue 9, station side: the position-hold mode's rules, previews and what Apply sends.

Against the in-process test robot (``FakeRobot``: the session's submit API with
the firmware's bounds check); the real session with the simulated firmware is
in ``test_position_hold_sim.py``.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr, validate_gains
from groundstation.design.model import model_for_states
from groundstation.ui.control_mode import (
    MODE_LABELS,
    describe,
    mode_from_label,
    mode_of,
)
from groundstation.ui.controller import Controller, replace_params
from groundstation.ui.design_adapter import StationDesigner
from groundstation.ui.live_model import XDOT_SPAN_FRAMES, LiveModel
from groundstation.ui.panels import format_preview, robot_mode_text
from groundstation.ui.rules import Refused
from groundstation.ui.status import RecordingState, format_status
from protocol.messages import Params
from protocol.spec import Command, Mode
from tests.ui.fakes import FakeRobot

Q_X, Q_XDOT, Q_PHI, Q_PHIDOT = POSITION_HOLD_WEIGHTS
R = 3.0


def make() -> tuple[FakeRobot, Controller]:
    robot = FakeRobot()
    c = Controller(robot, StationDesigner(), sim=robot)
    robot.listeners.append(c)
    robot.step(1)
    return robot, c


def test_position_hold_apply_sends_the_whole_4_state_set():
    robot, c = make()
    want = design_lqr(POSITION_HOLD_WEIGHTS, R).gains
    c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    sent = robot.sent_params[-1]
    for name in ("k_x", "k_xdot", "k_phi", "k_phidot"):
        assert getattr(sent, name) == pytest.approx(want[name], rel=1e-6)
    # The robot leans back toward its start: negative position gains, stiffer phi than the paper's.
    assert sent.k_x < 0 and sent.k_xdot < 0
    assert sent.k_phi > 29.6942
    assert (sent.q_x, sent.q_xdot, sent.q_phi, sent.q_phidot, sent.r) == pytest.approx(
        (Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    )
    # The gains the station sent stabilise all four states of the full model.
    check = validate_gains((sent.k_x, sent.k_xdot, sent.k_phi, sent.k_phidot))
    assert check.mode == "position_hold"
    st = c.param_state()
    assert st.outcome == "applied"
    assert mode_of(st.applied) == "position_hold"
    assert "K_x = " in st.text and "runs Position hold (4-state)" in st.text


def test_switching_back_to_the_paper_zeroes_every_position_field():
    robot, c = make()
    c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    assert mode_of(c.param_state().applied) == "position_hold"
    c.apply_lqr(1650.0, 25.0, 3.0)
    sent = robot.sent_params[-1]
    assert (sent.k_x, sent.k_xdot, sent.q_x, sent.q_xdot) == (0.0, 0.0, 0.0, 0.0)
    assert sent.k_phi == pytest.approx(29.6942, abs=1e-3)  # the paper's Table 3 row
    assert sent.k_phidot == pytest.approx(4.1158, abs=1e-3)
    assert mode_of(c.param_state().applied) == "paper"
    assert "runs Paper (2-state)" in c.param_state().text
    # The expert 2-state entry zeroes them too.
    c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    c.apply_k(30.0, 4.0)
    assert (robot.sent_params[-1].k_x, robot.sent_params[-1].q_x) == (0.0, 0.0)


@pytest.mark.parametrize(
    ("q_x", "q_xdot", "reason"),
    [
        (0.0, 0.0, "q_x = 0 leaves the position x uncontrolled"),
        (-1.0, 0.0, "Q_x = -1 is outside 0..20000"),
        (0.1, 1e9, "Q_xdot = 1e+09 is outside 0..2000"),
        (float("nan"), 0.0, "Q_x: nan is not finite"),
        ("0.1", 0.0, "not a number"),
        (None, 0.0, "not a number"),
    ],
)
def test_bad_position_weights_never_leave_the_station(q_x, q_xdot, reason):
    robot, c = make()
    text = c.apply_lqr4(q_x, q_xdot, Q_PHI, Q_PHIDOT, R)
    assert reason in text
    assert robot.sent_params == []
    assert c.param_state().outcome == "rejected"
    assert reason in format_preview(c.preview_lqr4(q_x, q_xdot, Q_PHI, Q_PHIDOT, R))


def test_expert_position_gains_are_checked_on_the_4_state_model():
    robot, c = make()
    # The paper's gains with K_x = 0: the position pole stays at 0 (drifts): refused.
    text = c.apply_k4(0.0, 0.0, 29.6942, 4.1158, q_x=Q_X)
    assert "not asymptotically stable" in text
    assert robot.sent_params == []
    # A positive K_x pushes the robot away from its start: unstable on the full model.
    assert "not asymptotically stable" in c.apply_k4(1.0, 0.0, 29.6942, 4.1158)
    assert "K_x = 600 is outside -500..500" in c.apply_k4(600.0, 0.0, 29.6942, 4.1158)
    assert robot.sent_params == []
    k = design_lqr(POSITION_HOLD_WEIGHTS, R).K
    c.apply_k4(*k, q_x=Q_X, q_xdot=Q_XDOT)
    sent = robot.sent_params[-1]
    assert (sent.k_x, sent.k_xdot) == pytest.approx(k[:2], rel=1e-6)
    assert (sent.q_x, sent.q_xdot) == pytest.approx((Q_X, Q_XDOT))
    preview = c.preview_k4(*k)
    assert preview.stable and preview.reason is None
    assert len(preview.poles) == 4 and max(p.real for p in preview.poles) < 0


def test_the_4_state_preview_shows_all_four_gains_poles_and_stability():
    _, c = make()
    p = c.preview_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    want = design_lqr(POSITION_HOLD_WEIGHTS, R)
    text = format_preview(p)
    for label, value in zip(("K_x", "K_xdot", "K_phi", "K_phidot"), want.K, strict=True):
        assert f"**{label}** = {value:.4f}" in text
    assert "**stable**" in text
    assert len(p.poles) == 4
    assert p.poles == pytest.approx(want.poles)
    # The 2-state preview keeps the paper's labels.
    assert "**K1** = 29.6942" in format_preview(c.preview_lqr(1650.0, 25.0, 3.0))


def test_a_mode_switch_while_armed_is_allowed_and_logged(caplog):
    robot, c = make()
    c.command(Command.ARM)
    robot.step(1)
    assert c.mode == Mode.ARMED
    with caplog.at_level(logging.INFO, logger="groundstation.ui.controller"):
        text = c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    assert "switch Paper (2-state) -> Position hold (4-state) while ARMED" in text
    assert any("while ARMED" in r.getMessage() for r in caplog.records)
    # the switch is its own line beside the operator's "apply" line
    switches = [e for e in robot.events if e[1:3] == ("ui", "control_mode")]
    assert len(switches) == 1
    assert robot.sent_params[-1].k_x != 0.0
    assert c.param_state().outcome == "applied"
    # Same law again (new weights): no switch is logged.
    c.apply_lqr4(Q_X * 2, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    assert [e for e in robot.events if e[1:3] == ("ui", "control_mode")] == switches
    c.apply_lqr(1650.0, 25.0, 3.0)
    switches = [e for e in robot.events if e[1:3] == ("ui", "control_mode")]
    assert len(switches) == 2
    assert "Position hold (4-state) -> Paper (2-state) while ARMED" in switches[-1][3]


def test_revert_goes_back_across_a_mode_switch():
    robot, c = make()
    c.apply_lqr(1650.0, 25.0, 3.0)
    paper = c.param_state().applied
    c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    c.revert()
    assert c.param_state().applied == paper
    assert mode_of(robot.sent_params[-1]) == "paper"


def test_the_mode_switch_accepts_only_its_own_labels():
    assert mode_from_label("Position hold (4-state)") == "position_hold"
    assert mode_from_label(MODE_LABELS["paper"]) == "paper"
    for junk in ("position_hold", "", None, 4, ["Paper (2-state)"]):
        with pytest.raises(Refused, match="is not one of"):
            mode_from_label(junk)


def test_the_robots_mode_is_read_from_the_echoed_gains():
    p = Params.defaults()
    assert mode_of(p) == "paper"
    assert mode_of(replace_params(p, q_x=1.0)) == "paper"  # a weight alone moves nothing
    hold = replace_params(p, k_x=-0.18, k_xdot=-1.08)
    assert mode_of(hold) == "position_hold"
    assert mode_of(replace_params(p, k_xdot=-1.0)) == "position_hold"
    assert "Position hold (4-state)" in robot_mode_text(hold)
    assert "K_x = -0.1800" in describe(hold)
    assert "unknown" in robot_mode_text(None)


def test_status_line_shows_x_x_dot_and_the_mode():
    robot, c = make()
    model = LiveModel(capacity=4096)
    robot.listeners.append(model)
    robot.step(5)
    text = format_status(model.status(), RecordingState(), now_s=model.now_s(), sim=True)
    assert "**control:** unknown" in text
    c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)  # the ack reaches the model
    robot.step(200)
    st = model.status()
    text = format_status(st, RecordingState(), now_s=model.now_s(), sim=True)
    assert "**control:** 4-state (position hold)" in text
    assert f"**x:** {st.x_m:+.3f} m" in text
    assert f"**x_dot:** {st.x_dot_mps:+.3f} m/s" in text
    c.apply_lqr(1650.0, 25.0, 3.0)
    text = format_status(model.status(), RecordingState(), now_s=model.now_s(), sim=True)
    assert "**control:** 2-state (paper)" in text


def test_x_dot_is_the_encoder_slope_over_a_short_span():
    robot = FakeRobot()  # drives at 0.02 m/s, encoders quantise x to 68 um
    model = LiveModel(capacity=4096)
    robot.listeners.append(model)
    robot.step(2000)  # 4 s at 500 Hz
    w = model.window(10.0)
    x, xdot = w.col("x_m"), w.col("x_dot_mps")
    assert np.all(xdot[:XDOT_SPAN_FRAMES] == 0.0)  # no slope before the span is full
    assert float(np.mean(xdot[XDOT_SPAN_FRAMES:])) == pytest.approx(0.02, rel=0.02)
    # One encoder count over the span bounds the noise (2 pi r / cpr / 2 per 20 ms).
    count_m = 2 * math.pi * 0.0325 / 1496
    assert float(np.max(np.abs(xdot[XDOT_SPAN_FRAMES:] - 0.02))) <= count_m / 0.02 + 1e-9
    assert x[-1] == pytest.approx(robot.x_m, abs=count_m)
    assert model.status().x_dot_mps == xdot[-1]


def test_the_default_weights_design_on_the_full_model():
    # The switch's defaults are the design part's: a stable 4-state loop with q_x > 0.
    assert Q_X > 0.0
    d = design_lqr(POSITION_HOLD_WEIGHTS, R, model=model_for_states(4))
    assert d.stable and len(d.K) == 4


def test_the_optimal_cost_beside_j_uses_the_4_state_p_in_position_hold():
    from types import SimpleNamespace

    from groundstation.ui.app import LiveApp
    from groundstation.ui.server import start_server

    server, _ = start_server("127.0.0.1", 0)
    try:
        app = LiveApp(server, LiveModel(capacity=64), None, designer=StationDesigner())
        arm = (math.radians(5.0), 0.1)
        hold = replace_params(
            Params.defaults(), k_x=-0.18, k_xdot=-1.08, q_x=Q_X, q_xdot=Q_XDOT, r=R
        )
        p4 = np.array(design_lqr(POSITION_HOLD_WEIGHTS, R).P)
        x0 = np.array((0.0, 0.0, *arm))
        got = app._j_opt(SimpleNamespace(arm_state=arm, applied=hold))
        assert got == pytest.approx(float(x0 @ p4 @ x0), rel=1e-9)
        p2 = np.array(design_lqr((1650.0, 25.0), 3.0).P)
        paper = app._j_opt(SimpleNamespace(arm_state=arm, applied=Params.defaults()))
        assert paper == pytest.approx(float(np.array(arm) @ p2 @ np.array(arm)), rel=1e-9)
        assert got != pytest.approx(paper, rel=1e-3)
    finally:
        server.stop()


def test_an_encoder_fallback_shows_the_2_state_law_until_disarmed():
    from protocol.messages import Event
    from protocol.spec import EventCode, EventLevel

    robot, c = make()
    model = LiveModel(capacity=4096)
    robot.listeners.append(model)
    c.apply_lqr4(Q_X, Q_XDOT, Q_PHI, Q_PHIDOT, R)
    c.command(Command.ARM)
    robot.step(10)

    def shown() -> tuple[str, str]:
        st = model.status()
        status = format_status(st, RecordingState(), now_s=model.now_s(), sim=True)
        return status, robot_mode_text(c.param_state().applied, c.encoder_fallback)

    status, panel = shown()
    assert "**control:** 4-state (position hold)" in status
    assert "Position hold (4-state)" in panel
    # The firmware: the left encoder is dead; it runs the 2-state law, params unchanged.
    robot._emit(Event(int(EventCode.ENCODER_FALLBACK), int(EventLevel.WARNING), 1, -6.5, "enc"))
    robot.step(10)
    status, panel = shown()
    assert "2-state (encoder fallback: 2-state law (left encoder dead)" in status
    assert "Paper (2-state), encoder fallback" in panel and "K_x = " in panel
    assert mode_of(c.param_state().applied) == "position_hold"  # the gains did not change
    c.command(Command.DISARM)
    robot.step(1)
    status, panel = shown()
    assert "**control:** 4-state (position hold)" in status
    assert c.encoder_fallback == 0 and "fallback" not in panel
