"""The setpoint nudge in the UI: the server-side rules, what the controller sends, the plot line.

Against the in-process test robot (``FakeRobot``, the firmware's NUDGE rule); the
panel on the real session and firmware is in ``test_position_hold_sim.py``.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS
from groundstation.ui import rules
from groundstation.ui.controller import Controller
from groundstation.ui.design_adapter import StationDesigner
from groundstation.ui.panels import nudge_text
from groundstation.ui.rules import Refused
from protocol.messages import Event, Params
from protocol.spec import Command, EventCode, EventLevel, Mode
from tests.ui.fakes import FakeRobot

HOLD = (*POSITION_HOLD_WEIGHTS, 3.0)


def make(*, hold: bool = True, arm: bool = True) -> tuple[FakeRobot, Controller]:
    robot = FakeRobot()
    c = Controller(robot, StationDesigner(), sim=robot)
    robot.listeners.append(c)
    robot.step(1)
    if hold:
        c.apply_lqr4(*HOLD)
    else:
        c.apply_lqr(1650.0, 25.0, 3.0)  # the paper's design, applied and echoed
    if arm:
        c.command(Command.ARM)
        robot.step(1)
    return robot, c


def nudges(robot: FakeRobot) -> list[float]:
    sent = zip(robot.sent_commands, robot.sent_args, strict=True)
    return [arg for command, arg in sent if command == Command.NUDGE]


def rules_params(**changes: float) -> Params:
    return msgspec.structs.replace(Params.defaults(), **changes)


def test_rules_refuse_a_nudge_without_a_running_position_hold() -> None:
    paper = Params.defaults()
    held = rules_params(k_x=-0.18, k_xdot=-1.06)
    cases = [
        (None, held, 0, "NUDGE: no telemetry from the robot yet"),
        (Mode.FAULT, held, 0, "NUDGE refused in FAULT: disarm first"),
        (Mode.READY, held, 0, "NUDGE needs position hold while ARMED (robot is READY)"),
        (Mode.ARMED, None, 0, "(the robot's parameters are not known yet)"),
        (Mode.ARMED, paper, 0, "(the robot runs the paper's 2-state law)"),
        (Mode.ARMED, held, 3, "(encoder fallback: the 2-state law until disarmed)"),
    ]
    for mode, applied, fallback, reason in cases:
        with pytest.raises(Refused) as exc:
            rules.check_nudge(mode, applied, fallback)
        assert reason in str(exc.value)
    rules.check_nudge(Mode.ARMED, held, 0)  # holds x: passes
    # A weight alone runs the x terms on the robot, but with K_x = 0 nothing would move.
    for no_k_x in (rules_params(q_x=0.1), rules_params(k_xdot=-1.0)):
        with pytest.raises(Refused) as exc:
            rules.check_nudge(Mode.ARMED, no_k_x, 0)
        assert "(K_x = 0: a setpoint moves nothing)" in str(exc.value)


def test_the_distance_field_is_bounded_to_the_robots_limit() -> None:
    assert rules.NUDGE_CM.check(10.0) == 10.0
    assert rules.NUDGE_CM.check(-10.0) == -10.0
    for bad, words in ((10.5, "outside -10..10"), (math.nan, "not finite"), ("5", "not a number")):
        with pytest.raises(Refused, match=words):
            rules.NUDGE_CM.check(bad)


def test_nudges_go_to_the_robot_and_add_up() -> None:
    robot, c = make()
    assert c.nudge_refusal() is None
    assert c.nudge(5.0, 1) == "NUDGE +5.0 cm: OK (mode ARMED)"  # the test robot answers at once
    assert c.command_text == "NUDGE +5.0 cm: OK (mode ARMED)"
    c.nudge(2.5, -1)
    assert c.command_text == "NUDGE -2.5 cm: OK (mode ARMED)"
    c.nudge(10.0, 1)
    assert nudges(robot) == pytest.approx([0.05, -0.025, 0.10])
    assert robot.nudge_setpoint_m == pytest.approx(0.125)


@pytest.mark.parametrize(
    ("distance", "direction", "reason"),
    [
        (12.0, 1, "Nudge (cm) = 12 is outside -10..10"),
        (math.inf, -1, "Nudge (cm): inf is not finite"),
        (None, 1, "Nudge (cm): None is not a number"),
        (0.0, 1, "NUDGE of 0 cm moves nothing"),
        (5.0, 2, "NUDGE: direction 2 is not +1 or -1"),
    ],
)
def test_bad_values_never_leave_the_station(distance: object, direction: int, reason: str) -> None:
    robot, c = make()
    assert c.nudge(distance, direction) == f"station refused: {reason}"
    assert nudges(robot) == []


def test_no_nudge_unless_position_hold_runs_while_armed() -> None:
    robot, c = make(hold=True, arm=False)  # READY
    assert c.nudge_refusal() == "NUDGE needs position hold while ARMED (robot is READY)"
    assert c.nudge(5.0, 1).startswith("station refused: NUDGE needs position hold while ARMED")
    robot, c = make(hold=False)  # ARMED, paper
    assert "paper's 2-state law" in (c.nudge_refusal() or "")
    c.nudge(5.0, 1)
    assert nudges(robot) == []
    # Position hold, then the firmware's encoder fallback: refused until DISARM.
    robot, c = make()
    robot._emit(Event(int(EventCode.ENCODER_FALLBACK), int(EventLevel.WARNING), 1, 4.0, ""))
    assert c.nudge(5.0, 1) == (
        "station refused: NUDGE needs position hold while ARMED "
        "(encoder fallback: the 2-state law until disarmed)"
    )
    assert nudges(robot) == []


def test_the_robot_has_the_last_word() -> None:
    # The controller thinks position hold runs (its applied set), the robot does not.
    robot, c = make()
    robot.params = Params.defaults()
    c.nudge(5.0, 1)
    assert c.command_text == (
        "NUDGE +5.0 cm refused by the robot REFUSED_MODE: REFUSED_MODE (mode ARMED)"
    )
    assert robot.nudge_setpoint_m == 0.0


def test_the_nudge_line_and_the_plot_setpoint() -> None:
    assert nudge_text("NUDGE needs position hold while ARMED (robot is READY)", None) == (
        "_NUDGE needs position hold while ARMED (robot is READY)_"
    )
    assert nudge_text(None, 0.1234) == "holding x = +0.123 m (the position plot's dashed line)"
    # A link without Session.position_hold (the test robot) has no setpoint to draw.
    _, c = make()
    assert c.setpoint_m() is None


def test_the_position_chart_draws_the_setpoint_or_follows_x() -> None:
    from groundstation.ui.live_model import LiveModel
    from groundstation.ui.plots import LivePlots
    from groundstation.ui.server import start_server

    robot = FakeRobot()
    model = LiveModel(capacity=1024)
    robot.listeners.append(model)
    robot.step(200)
    server, _ = start_server("127.0.0.1", 0)
    try:
        plots = LivePlots(server, sim=False)
        window = model.window(10.0)
        plots.update(window, None, 0.25)
        t, x, _x_dot, setpoint = plots.handles["x"].data
        assert len(t) > 2
        assert np.all(setpoint == 0.25)
        plots.update(window, None, None)  # no hold: the dashed line lies on x
        _, x, _, setpoint = plots.handles["x"].data
        assert np.array_equal(setpoint, x)
    finally:
        server.stop()
