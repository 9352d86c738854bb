"""The session hub against the pty robot: parameters, commands, supervision, buffers."""

from __future__ import annotations

import math
import time

import msgspec
import numpy as np
import pytest

from groundstation.errors import DesignError
from groundstation.link.pty_robot import PtyRobot
from groundstation.session import Session
from protocol.codec import StreamDecoder
from protocol.messages import ParamGet, Params, ParamSet, Telemetry, params_hash
from protocol.spec import Command, CommandStatus, Fault, Mode, ParamStatus

from .conftest import Recorder, make_session, wait_until


def gains(**changes: float) -> Params:
    return msgspec.structs.replace(Params.defaults(), **changes)


def station_frames(robot: PtyRobot, start: int = 0) -> list[object]:
    """Decode, independently of the peer's own bookkeeping, the bytes the station sent."""
    return [r.message for r in StreamDecoder().feed(bytes(robot.received_bytes[start:]))]


def test_param_set_round_trip_with_ack(
    session: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    wanted = gains(k_phi=35.5, k_phidot=4.5, kf_r=2.0)
    result = session.set_params(wanted)
    assert result.ok
    assert result.status == ParamStatus.OK
    assert result.attempts == 1
    assert result.round_trip_s is not None
    assert 0 < result.round_trip_s < 0.5
    assert robot.params == wanted  # the robot holds exactly what was asked (f32 values)
    sent = robot.param_sets()
    assert len(sent) == 1
    assert sent[0].request_id == result.request_id
    state = session.params_state()
    assert state.applied == wanted
    assert state.desired == wanted
    assert state.pending is None
    assert state.applied_hash == params_hash(wanted)
    wait_until(lambda: session.params_state().robot_hash == params_hash(wanted), 1.5)
    assert session.params_state().verified
    recorder.wait_for("params_applied")


def test_set_gains_keeps_the_other_parameters(session: Session, robot: PtyRobot) -> None:
    assert session.set_params(gains(kf_r=3.0)).ok
    result = session.set_gains((0.0, 0.0, 40.0, 5.0))
    assert result.ok
    assert robot.params.kf_r == 3.0
    assert robot.params.k_phi == 40.0


@pytest.mark.parametrize(
    ("changes", "status", "words"),
    [
        ({"k_phi": math.nan}, ParamStatus.NOT_FINITE, "not finite"),
        ({"k_phidot": math.inf}, ParamStatus.NOT_FINITE, "not finite"),
        ({"kf_r": -math.inf}, ParamStatus.NOT_FINITE, "not finite"),
        ({"k_phi": 600.0}, ParamStatus.OUT_OF_BOUNDS, "outside"),
        ({"arm_window_deg": 45.0}, ParamStatus.OUT_OF_BOUNDS, "outside"),
        ({"loop_hz": 50}, ParamStatus.OUT_OF_BOUNDS, "outside"),
        # Too little angle feedback: gravity wins, the closed loop is unstable.
        ({"k_phi": 1.0, "k_phidot": 0.1}, ParamStatus.UNSTABLE, "stable"),
    ],
)
def test_bad_parameters_never_leave_the_station(
    session: Session,
    robot: PtyRobot,
    changes: dict[str, float],
    status: ParamStatus,
    words: str,
) -> None:
    time.sleep(0.05)  # let the start-up PARAM_GET be answered
    start = len(robot.received_bytes)
    with pytest.raises(DesignError, match=words) as info:
        session.set_params(gains(**changes))
    assert "\n" not in str(info.value)
    time.sleep(0.1)
    assert bytes(robot.received_bytes[start:]) == b""  # not one byte went out
    assert not [m for m in station_frames(robot) if isinstance(m, ParamSet)]
    state = session.params_state()
    assert state.rejected is not None
    assert state.rejected.status == status
    assert state.rejected.station_side
    assert state.applied == Params.defaults()
    assert robot.params == Params.defaults()


def test_robot_side_rejection_is_reported(session: Session, robot: PtyRobot) -> None:
    robot.set_mode(Mode.ARMED)
    wait_until(lambda: session.snapshot().mode == Mode.ARMED)
    # Station mirror: loop_hz does not change while ARMED, nothing sent.
    result = session.set_params(gains(loop_hz=250))
    assert result.outcome == "rejected"
    assert result.status == ParamStatus.REFUSED_MODE
    assert result.station_side
    assert not robot.param_sets()


def test_param_ack_timeout_retries_then_gives_up(session: Session, robot: PtyRobot) -> None:
    robot.ack_params = False
    result = session.set_params(gains(k_phi=33.0))
    assert result.outcome == "timeout"
    assert result.attempts == 3
    sent = robot.param_sets()
    assert len(sent) == 3
    assert {m.request_id for m in sent} == {result.request_id}  # retries reuse the id
    assert session.params_state().pending is None


def test_newer_set_supersedes_a_pending_one(session: Session, robot: PtyRobot) -> None:
    robot.ack_params = False
    first = session.submit_params(gains(k_phi=31.0))
    wait_until(lambda: len(robot.param_sets()) == 1, 1.0)  # received, not answered
    robot.ack_params = True
    second = session.set_params(gains(k_phi=32.0))
    assert first.result(timeout=1.0).outcome == "superseded"
    assert second.ok
    assert robot.params.k_phi == 32.0


def test_commands_with_ack(session: Session, robot: PtyRobot, recorder: Recorder) -> None:
    result = session.arm()
    assert result.ok
    assert result.mode == Mode.ARMED
    assert result.round_trip_s is not None
    assert robot.mode == Mode.ARMED
    assert session.reset_j().ok
    assert session.disarm().ok
    assert session.ping().ok
    assert session.save_params().ok
    wait_until(lambda: session.snapshot().mode == Mode.DISARMED)
    recorder.wait_for("mode")
    sent = [m.command for m in robot.commands() if m.request_id != 0]
    assert sent == [Command.ARM, Command.RESET_J, Command.DISARM, Command.PING, Command.SAVE_PARAMS]


def test_station_refuses_arm_outside_ready_and_everything_but_disarm_in_fault(
    session: Session, robot: PtyRobot
) -> None:
    robot.set_mode(Mode.DISARMED)
    wait_until(lambda: session.snapshot().mode == Mode.DISARMED)
    before = len(robot.commands())
    refused = session.arm()
    assert refused.outcome == "refused"
    assert refused.status == CommandStatus.REFUSED_MODE
    assert refused.station_side
    robot.set_mode(Mode.READY)
    robot.tilt_deg = 15.0  # outside the 10 deg arm window
    wait_until(lambda: (session.latest() or robot._telemetry()).kf_angle_deg == 15.0)
    assert session.arm().status == CommandStatus.REFUSED_TILT
    robot.tilt_deg = 0.0
    robot.set_fault(Fault.TILT)
    wait_until(lambda: session.snapshot().fault == Fault.TILT)
    for command in (Command.ARM, Command.CALIBRATE, Command.RESET_J, Command.REBOOT):
        result = session.command(command)
        assert result.status == CommandStatus.REFUSED_FAULT
        assert result.station_side
    assert len(robot.commands()) == before  # nothing was sent
    assert session.ping().ok  # the firmware answers PING in every mode
    assert session.disarm().ok
    wait_until(lambda: session.snapshot().mode == Mode.DISARMED)


def test_command_timeout(session: Session, robot: PtyRobot, recorder: Recorder) -> None:
    robot.ack_commands = False
    start = time.monotonic()
    result = session.ping()
    took_s = time.monotonic() - start
    assert result.outcome == "timeout"
    assert result.status is None
    assert 0.25 < took_s < 1.5  # command_timeout_s = 0.3
    recorder.wait_for("command_timeout")


def test_unplug_replug_resends_pending_gains_and_verifies_the_hash(
    session: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    assert session.set_params(gains(k_phi=36.0)).ok
    robot.unplug()
    recorder.wait_for("disconnected", 1.0)
    wanted = gains(k_phi=37.0, k_phidot=4.75)
    pending = session.set_params(wanted, timeout_s=0.2)
    assert pending.outcome == "pending"
    assert session.params_state().pending == wanted
    mark = len(recorder.events)
    time.sleep(0.2)
    robot.replug()
    replugged = time.monotonic()
    recorder.wait_for("reconnected", 1.0, after=mark)
    assert time.monotonic() - replugged < 1.0
    recorder.wait_for("params_verified", 1.0, after=mark)  # hash of k_phi=36 set
    wait_until(lambda: session.params_state().applied == wanted, 1.0)
    assert robot.params == wanted
    state = session.params_state()
    assert state.pending is None
    assert state.desired == wanted


def test_params_changed_behind_the_station_are_read_back(
    session: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    robot.unplug()
    recorder.wait_for("disconnected", 1.0)
    other = gains(k_phi=45.0)
    robot.set_params(other)  # e.g. someone else tuned it meanwhile
    mark = len(recorder.events)
    robot.replug()
    recorder.wait_for("params_mismatch", 1.0, after=mark)
    wait_until(lambda: session.params_state().applied == other, 1.0)
    assert any(isinstance(m, ParamGet) for m in station_frames(robot))


def test_reboot_asks_the_user_without_auto_reapply(
    session: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    wanted = gains(k_phi=38.0)
    assert session.set_params(wanted).ok
    time.sleep(0.3)
    robot.send(robot.hello())  # a heartbeat with 0.3 s of uptime to go back from
    time.sleep(0.05)
    sets_before = len(robot.param_sets())
    robot.reboot()
    recorder.wait_for("reboot", 1.0)
    recorder.wait_for("reapply_needed", 1.0)
    wait_until(lambda: session.params_state().applied == Params.defaults(), 1.0)
    time.sleep(0.2)
    assert len(robot.param_sets()) == sets_before  # nothing re-sent on its own
    state = session.params_state()
    assert state.reapply_needed
    assert state.desired == wanted
    assert session.snapshot().reboots == 1
    assert session.reapply_params().ok
    assert robot.params == wanted
    assert not session.params_state().reapply_needed


def test_reboot_reapplies_with_auto_reapply(robot: PtyRobot, recorder: Recorder) -> None:
    session = make_session(robot, recorder, auto_reapply=True)
    try:
        wait_until(lambda: session.params_state().applied is not None)
        wanted = gains(k_phi=39.0)
        assert session.set_params(wanted).ok
        time.sleep(0.3)
        robot.send(robot.hello())
        time.sleep(0.05)
        robot.reboot()
        recorder.wait_for("params_reapply", 1.0)
        wait_until(lambda: robot.params == wanted, 1.0)
        wait_until(lambda: session.params_state().applied == wanted, 1.0)
    finally:
        session.close()


def test_snapshot_window_and_listeners(
    session: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    time.sleep(1.3)
    snap = session.snapshot()
    assert snap.connected
    assert snap.link_state == "connected"
    assert snap.hello is not None
    assert snap.mode == Mode.READY
    assert snap.telemetry is not None
    assert snap.params.applied == Params.defaults()
    assert snap.link.frames > 0
    assert snap.link.connected
    assert not snap.recording.active
    assert snap.frames > 400
    window = session.window(1.0, ["seq", "kf_angle_deg", "t_us"])
    assert 300 < window.rows < 700
    assert window.t_s[-1] == 0.0
    assert -1.0 <= window.t_s[0] < -0.9
    assert np.all(np.diff(window["t_us"]) > 0)
    assert set(window) == {"seq", "kf_angle_deg", "t_us"}
    decimated = session.window(1.0, ["seq"], max_points=50)
    assert decimated.rows <= 50
    assert decimated["seq"][-1] == window["seq"][-1]
    with recorder.lock:
        telemetry = [r for _, r in recorder.frames if isinstance(r.message, Telemetry)]
        assert recorder.stats  # on_link_stats at least once in 1.3 s
    assert len(telemetry) >= window.rows
    assert telemetry[-1].seq >= window["seq"][-1]
    with pytest.raises(KeyError):
        session.window(1.0, ["no_such_field"])


def test_feed_truth_reaches_listeners(session: Session, recorder: Recorder) -> None:
    from groundstation.listener import SimTruth

    session.feed_truth(time.time_ns(), SimTruth(0.1, 1.0, 2.0, 0.3, 0.4))
    wait_until(lambda: len(recorder.truth) == 1, 1.0)
    assert session.snapshot().truth == SimTruth(0.1, 1.0, 2.0, 0.3, 0.4)


def test_reboot_command_round_trip(session: Session, robot: PtyRobot, recorder: Recorder) -> None:
    time.sleep(0.3)
    robot.send(robot.hello())
    time.sleep(0.05)
    result = session.reboot()
    assert result.ok
    event = recorder.wait_for("reboot", 1.0)
    assert "SOFTWARE" in event.text
    wait_until(lambda: session.snapshot().mode == Mode.DISARMED, 1.0)
    assert session.snapshot().reboots == 1
    assert not session.params_state().reapply_needed  # nothing was changed before


def test_robot_side_rejection_keeps_the_applied_set(
    session: Session, robot: PtyRobot, recorder: Recorder
) -> None:
    robot.force_param_status = ParamStatus.BAD_LENGTH
    result = session.set_params(gains(k_phi=41.0))
    assert result.outcome == "rejected"
    assert result.status == ParamStatus.BAD_LENGTH
    assert result.field == "k_x"
    assert not result.station_side
    state = session.params_state()
    assert state.applied == Params.defaults()  # the ack carries the unchanged set
    assert state.rejected is not None
    assert state.rejected.params.k_phi == 41.0
    assert not state.rejected.station_side
    recorder.wait_for("params_rejected")


def test_station_refuses_calibrate_save_reboot_while_armed(
    session: Session, robot: PtyRobot
) -> None:
    assert session.arm().ok
    wait_until(lambda: session.snapshot().mode == Mode.ARMED)
    before = len(robot.commands())
    for command in (Command.CALIBRATE, Command.SAVE_PARAMS, Command.REBOOT):
        result = session.command(command)
        assert result.outcome == "refused"
        assert result.status == CommandStatus.REFUSED_MODE
        assert result.station_side
    assert len(robot.commands()) == before
    assert session.disarm().ok


def test_an_unconfirmed_robot_is_refused_arm_in_one_line_unless_overridden(
    session: Session, robot: PtyRobot
) -> None:
    unconfirmed = msgspec.structs.replace(Params.defaults(), wiring_confirmed=0)
    assert session.set_params(unconfirmed).ok
    refused = session.arm()
    assert refused.status == CommandStatus.REFUSED_WIRING
    assert refused.station_side  # the station's mirror: nothing sent
    assert refused.reason == (
        "ARM refused: this robot's wiring was never confirmed (run groundstation bringup, or "
        "give it a robot file whose [wiring] has confirmed = true)"
    )
    assert not [m for m in robot.commands() if m.command == Command.ARM]
    armed = session.arm(unconfirmed_wiring=True)
    assert armed.ok, armed.reason
    (sent,) = [m for m in robot.commands() if m.command == Command.ARM]
    assert sent.arg == 1.0
    session.disarm()
