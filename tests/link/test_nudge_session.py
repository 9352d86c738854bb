"""The setpoint nudge (issue 9) through the session: the station's rules, the robot's answer,
the setpoint the session keeps, and the nudge in the MCAP recording.

Against the pty robot, which answers NUDGE the way the firmware does (the firmware's own
answer is tested in ``firmware/tests/test_robot.c`` and on the simulated chip in
``tests/sim/test_nudge.py``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest
from mcap.reader import make_reader

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.link.pty_robot import PtyRobot
from groundstation.record import Recorder as McapRecorder
from groundstation.session import Session
from protocol.messages import CommandMsg, Params
from protocol.spec import Command, CommandStatus, Mode

from .conftest import Recorder, make_session, wait_until


def hold_params() -> Params:
    """The 4-state design of POSITION_HOLD_WEIGHTS, R = 3, with its weights (as the UI sends)."""
    k = design_lqr(POSITION_HOLD_WEIGHTS, 3.0).gains
    q_x, q_xdot, q_phi, q_phidot = POSITION_HOLD_WEIGHTS
    return msgspec.structs.replace(
        Params.defaults(),
        k_x=k["k_x"],
        k_xdot=k["k_xdot"],
        k_phi=k["k_phi"],
        k_phidot=k["k_phidot"],
        q_x=q_x,
        q_xdot=q_xdot,
        q_phi=q_phi,
        q_phidot=q_phidot,
    )


def nudges_sent(robot: PtyRobot) -> list[CommandMsg]:
    return [m for m in robot.commands() if m.command == Command.NUDGE]


@pytest.fixture
def held(session: Session, robot: PtyRobot) -> Iterator[Session]:
    """ARMED with position hold applied and seen running by the session."""
    assert session.set_params(hold_params()).ok
    assert session.arm().ok
    wait_until(lambda: session.position_hold().active)
    yield session
    session.disarm()


def test_nudges_add_up_on_the_robot_and_in_the_session(
    held: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    state = held.position_hold()
    assert (state.setpoint_m, state.origin_m, state.encoder_fallback) == (0.0, 0.0, 0)
    result = held.nudge(0.05)
    assert result.ok and result.status == CommandStatus.OK and not result.station_side
    assert robot.nudge_setpoint_m == pytest.approx(0.05, abs=1e-7)  # the f32 of 0.05
    assert held.position_hold().setpoint_m == pytest.approx(0.05)
    event = recorder.wait_for("nudge")
    assert event.text == "NUDGE +5.0 cm: setpoint +5.0 cm from where position hold began"
    assert held.nudge(0.05).ok
    assert held.nudge(-0.02).ok
    assert held.position_hold().setpoint_m == pytest.approx(0.08)
    assert robot.nudge_setpoint_m == pytest.approx(0.08, abs=1e-7)
    # The bound itself passes (the firmware compares the f32 values, inclusive).
    assert held.nudge(-0.10).ok
    assert held.position_hold().setpoint_m == pytest.approx(-0.02)
    assert [m.arg for m in nudges_sent(robot)] == pytest.approx([0.05, 0.05, -0.02, -0.10])


@pytest.mark.parametrize(
    ("distance_m", "reason"),
    [
        (0.5, "nudge 0.5 m beyond +-0.10 m per command"),
        (-0.1001, "nudge -0.1001 m beyond +-0.10 m per command"),
        (math.nan, "nudge nan m is not a finite distance"),
        (math.inf, "nudge inf m is not a finite distance"),
    ],
)
def test_bad_distances_never_leave_the_station(
    held: Session, robot: PtyRobot, distance_m: float, reason: str
) -> None:
    result = held.nudge(distance_m)
    assert result.outcome == "refused"
    assert result.status == CommandStatus.INVALID_ARG
    assert result.station_side
    assert result.reason == reason
    assert nudges_sent(robot) == []
    assert held.position_hold().setpoint_m == 0.0


def test_nudge_needs_position_hold_while_armed(session: Session, robot: PtyRobot) -> None:
    # READY (the robot's start): nothing to move.
    wait_until(lambda: session.snapshot().mode == Mode.READY)
    result = session.nudge(0.05)
    assert (result.status, result.station_side) == (CommandStatus.REFUSED_MODE, True)
    assert result.reason == "NUDGE needs position hold while ARMED (robot is ready)"
    # ARMED in the paper's 2-state mode.
    assert session.arm().ok
    wait_until(lambda: session.snapshot().mode == Mode.ARMED)
    result = session.nudge(0.05)
    assert result.status == CommandStatus.REFUSED_MODE
    assert result.reason == (
        "NUDGE needs position hold while ARMED (the robot runs the paper's 2-state law)"
    )
    assert not session.position_hold().active
    # A bad distance in the wrong mode is a mode refusal first, as on the robot.
    assert session.nudge(math.nan).status == CommandStatus.REFUSED_MODE
    assert nudges_sent(robot) == []
    # The paper's gains with a position weight: the robot runs its x terms (J counts x),
    # but with K_x = 0 a setpoint moves nothing.
    assert session.set_params(msgspec.structs.replace(Params.defaults(), q_x=0.1)).ok
    wait_until(lambda: session.position_hold().active)
    result = session.nudge(0.03)
    assert (result.status, result.station_side) == (CommandStatus.REFUSED_MODE, True)
    assert result.reason.endswith("(K_x = 0: a setpoint moves nothing)")
    # Position hold switched on while ARMED: the hold starts there, nudges pass.
    assert session.set_params(hold_params()).ok
    wait_until(lambda: session.position_hold().active)
    assert session.nudge(0.03).ok
    # A new ARM starts the setpoint afresh.
    assert session.disarm().ok
    wait_until(lambda: not session.position_hold().active)
    assert session.position_hold().setpoint_m == 0.0
    assert session.nudge(0.03).status == CommandStatus.REFUSED_MODE
    assert session.calibrate().ok
    wait_until(lambda: session.snapshot().mode == Mode.READY)
    assert session.arm().ok
    wait_until(lambda: session.position_hold().active)
    assert session.position_hold().setpoint_m == 0.0
    assert robot.nudge_setpoint_m == 0.0
    assert len(nudges_sent(robot)) == 1


def test_encoder_fallback_ends_the_hold_until_disarm(held: Session, robot: PtyRobot) -> None:
    assert held.nudge(0.04).ok
    robot.encoder_fallback(2)
    wait_until(lambda: held.position_hold().encoder_fallback == 2)
    state = held.position_hold()
    assert not state.active and state.setpoint_m == 0.0
    result = held.nudge(0.04)
    assert result.status == CommandStatus.REFUSED_MODE and result.station_side
    assert "encoder fallback" in result.reason
    assert len(nudges_sent(robot)) == 1


def test_the_robot_refuses_when_the_station_was_wrong(held: Session, robot: PtyRobot) -> None:
    # The robot's gains changed behind the station's back (a reflash, another station):
    # the station still sends, the robot's own rule answers REFUSED_MODE.
    robot.set_params(Params.defaults())
    result = held.nudge(0.05)
    assert result.outcome == "refused"
    assert result.status == CommandStatus.REFUSED_MODE
    assert not result.station_side
    assert robot.nudge_setpoint_m == 0.0
    assert held.position_hold().setpoint_m == 0.0


def test_a_nudge_is_in_the_recording(robot: PtyRobot, recorder: Recorder, tmp_path: Path) -> None:
    path = tmp_path / "nudge.mcap"
    mcap = McapRecorder(path)
    session = make_session(robot, recorder)
    session.add_listener(mcap)
    try:
        wait_until(lambda: session.params_state().applied is not None)
        assert session.set_params(hold_params()).ok
        assert session.arm().ok
        wait_until(lambda: session.position_hold().active)
        assert session.nudge(0.05).ok
        assert session.nudge(0.5).status == CommandStatus.INVALID_ARG
        recorder.wait_for("command_refused")
    finally:
        session.close()
        mcap.close()
    logs: list[tuple[str, str]] = []
    with path.open("rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            if channel.topic == "/log":
                entry = json.loads(message.data)
                logs.append((entry["name"], entry["message"]))
    acks = [text for name, text in logs if name == "robot.command_ack" and "nudge" in text]
    assert len(acks) == 1 and acks[0].startswith("command nudge: ok, mode armed")
    assert ("command.nudge", "NUDGE +5.0 cm: setpoint +5.0 cm from where position hold began") in (
        logs
    )
    assert (
        "command.command_refused",
        "NUDGE: nudge 0.5 m beyond +-0.10 m per command",
    ) in logs
