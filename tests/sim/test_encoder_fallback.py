"""Position hold on the simulated robot without its encoders (issue 9), the real firmware ELF.

The 4-state gains of ``groundstation.design`` for ``POSITION_HOLD_WEIGHTS`` (R = 3,
500 Hz) are applied, the robot is armed and the harness kills both encoders
(``SimulatedRobot.set_encoders(False)``): hard pushes then drive the motors
without a count, the firmware reports ENCODER_FALLBACK (arg 3: both wheels)
and balances on with the paper's 2-state law (u without the x terms).

The balancing run uses the gravity-only accelerometer (``accel_gravity_only``):
with the real chip's specific-force model the encoders also feed the
firmware's wheel-acceleration compensation (``firmware/core/accel_comp.c``),
and without it the accelerating-lean mode of the uncompensated law comes
back and tips the robot within ~5 s whatever law runs (firmware/README.md,
"Encoder fault fallback"); that is the compensation's limit, not the
fallback's. On the real chip's model the test asserts the end of that story
instead: the fallback, then FAULT ENCODER with the motors off. The loop-CPU
budget of the 4-state law is measured on the real chip's model (seed 1, as
firmware/README.md).
"""

from __future__ import annotations

import math
import statistics

import msgspec
import pytest

from groundstation.design import POSITION_HOLD_WEIGHTS
from groundstation.design.robot_design import design_for_robot
from groundstation.errors import SimError
from groundstation.robot import load_robot
from groundstation.robot.firmware_params import params_for_robot
from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware
from groundstation.sim.headless import MotorModel
from protocol import messages as msg
from protocol.spec import (
    Command,
    CommandStatus,
    EventCode,
    EventLevel,
    Fault,
    Mode,
    ParamStatus,
)

from .station import Station

pytestmark = pytest.mark.sim

LOOP_HZ = 500
PUSH_RAD_S = 3.0
PUSH_EVERY_S = 0.6
MAX_PUSHES = 12


def _position_hold_params(drive: MotorModel = "dc") -> msg.Params:
    """The robot file's position hold (the gentle weights) designed at 500 Hz on its model.

    On the DC robot the wheeled model; on the ideal force source the paper's cart.
    """
    robot = load_robot()
    model = "wheeled" if drive == "dc" else "cart"
    design = design_for_robot(robot, states=4, model=model, rate_hz=LOOP_HZ)
    assert design.q[:2] == POSITION_HOLD_WEIGHTS[:2]
    return params_for_robot(robot, design, drive=drive)


def _arm_position_hold(
    robot: SimulatedRobot, station: Station, *, drive: MotorModel = "dc"
) -> tuple[msg.Params, float]:
    station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
    ack = station.set_params(_position_hold_params(drive))
    assert ack.status == ParamStatus.OK
    assert ack.params.k_x != 0.0
    assert station.command(Command.ARM).status == CommandStatus.OK
    released_t_s = float(robot.wait_event("released", timeout_s=30)["t"])
    return ack.params, released_t_s


def _u_two_state(p: msg.Params, t: msg.Telemetry) -> float:
    c = math.pi / 180.0
    return -(p.k_phi * c * t.kf_angle_deg + p.k_phidot * c * (t.gyro_rate_dps - t.kf_bias_dps))


def _fallbacks(station: Station) -> list[msg.Event]:
    return [e for e in station.messages(msg.Event) if e.code == EventCode.ENCODER_FALLBACK]


def _event_time_s(station: Station, code: EventCode) -> float:
    """Robot time of the TELEMETRY frame sent in the iteration of the first ``code`` EVENT."""
    t_s = 0.0
    for r in station.frames():
        if isinstance(r.message, msg.Telemetry):
            t_s = r.message.t_us * 1e-6
        elif isinstance(r.message, msg.Event) and r.message.code == code:
            # The event goes out before its iteration's TELEMETRY (t_s + 1 period, give or
            # take the read's start jitter): half a period later is after the trip iteration.
            return t_s + 1.5 / LOOP_HZ
    raise AssertionError(f"no {code.name} event")


def test_dead_encoders_fall_back_to_the_2_state_law_and_keep_balancing() -> None:
    """The law's switch, on the paper's force-driven cart (with DC motors see below).

    With DC motors the drive needs the wheels' speed for the back-EMF: with both encoders
    dead it drives as if the wheels stood still, the force falls short at speed, and any
    2-state law loses the robot (measured: the same run on the DC robot, gravity-only
    accelerometer, 3 rad/s push: FAULT TILT 0.33 s after the kill). There the story is
    the next test's: the fallback, then FAULT ENCODER with the motors off.
    """
    robot = SimulatedRobot(
        ensure_firmware(),
        config=SimConfig(seed=3, accel_gravity_only=True, motor_model="ideal_force"),
        fast=True,
    )
    station = Station(robot, truth_hz=200.0)
    try:
        params, released_t_s = _arm_position_hold(robot, station, drive="ideal_force")
        station.wait_t(released_t_s + 2.0)
        assert not _fallbacks(station)  # healthy encoders: position hold runs
        robot.set_encoders(False)
        t_kill_s = station.t_s()
        pushes = 0
        while not _fallbacks(station) and pushes < MAX_PUSHES:
            robot.push(PUSH_RAD_S if pushes % 2 == 0 else -PUSH_RAD_S)
            pushes += 1
            station.wait_t(station.t_s() + PUSH_EVERY_S)
        events = _fallbacks(station)
        assert events, f"no ENCODER_FALLBACK after {pushes} pushes of {PUSH_RAD_S} rad/s"
        t_event_s = _event_time_s(station, EventCode.ENCODER_FALLBACK)
        assert t_event_s > t_kill_s
        station.wait_t(t_event_s + 5.0)
        tel = station.telemetry()
        truth = list(station.truth)
        events = _fallbacks(station)
    finally:
        station.close()
        robot.close()
    assert len(events) == 1  # reported once
    assert events[0].arg == 3  # both wheels
    assert events[0].level == EventLevel.WARNING
    assert abs(events[0].value) >= 0.5 * params.u_max  # the hard drive that got no counts
    # From the iteration after the trip on (the trip's own iteration still had the x terms).
    after = [t for t in tel if t_event_s < t.t_us * 1e-6 <= t_event_s + 5.0]
    assert len(after) > 0.95 * 5.0 * LOOP_HZ
    assert all(t.mode == Mode.ARMED for t in after)
    # The law really dropped K_x and K_xdot: u is the 2-state law of the same gains.
    assert max(abs(t.u - _u_two_state(params, t)) for t in after) < 1e-3
    # Before the kill the x terms were in u (the robot stood off its ARM spot).
    before = [t for t in tel if released_t_s + 1.0 < t.t_us * 1e-6 < t_kill_s]
    assert max(abs(t.u - _u_two_state(params, t)) for t in before) > 1e-3
    phi_deg = [
        abs(math.degrees(s.phi_rad)) for s in truth if t_event_s <= s.t_sim_s <= t_event_s + 5.0
    ]
    assert len(phi_deg) > 0.9 * 5.0 * 200
    assert max(phi_deg) < 10.0
    assert not any(s.fallen for s in truth)


def test_on_the_real_chip_dead_encoders_end_in_fault_encoder() -> None:
    """Real-chip accelerometer: without encoders there is no compensation either, the lean
    runs away under both laws; the fallback comes, then FAULT ENCODER stops the motors
    (measured: fallback 3.9 s after the kill, fault 0.3 s later, before the body lands)."""
    robot = SimulatedRobot(ensure_firmware(), config=SimConfig(seed=1), fast=True)
    station = Station(robot, truth_hz=200.0)
    try:
        _, released_t_s = _arm_position_hold(robot, station)
        station.wait_t(released_t_s + 2.0)
        robot.set_encoders(False)
        robot.push(1.0)
        station.wait_for(
            lambda: any(t.mode == Mode.FAULT for t in station.telemetry()), timeout_s=60.0
        )
        fault = next(t for t in station.telemetry() if t.mode == Mode.FAULT)
        station.wait_t(fault.t_us * 1e-6 + 0.3)
        events = station.messages(msg.Event)
        truth = list(station.truth)
    finally:
        station.close()
        robot.close()
    assert fault.fault == Fault.ENCODER
    codes = [
        (e.code, e.arg) for e in events if e.code in (EventCode.ENCODER_FALLBACK, EventCode.FAULT)
    ]
    assert codes == [(EventCode.ENCODER_FALLBACK, 3), (EventCode.FAULT, Fault.ENCODER)]
    after = [s for s in truth if s.t_sim_s > fault.t_us * 1e-6 + 0.01]
    assert after
    assert all(s.u_n == 0.0 for s in after)  # motors off


@pytest.mark.parametrize("drive", ["ideal_force", "dc"])
def test_position_hold_loop_cpu_within_half_the_period(drive: MotorModel) -> None:
    """Mean ``loop_us`` ARMED with the 4-state law: <= 50 % of the 2 ms period (budget)."""
    robot = SimulatedRobot(
        ensure_firmware(), config=SimConfig(seed=1, motor_model=drive), fast=True
    )
    station = Station(robot, truth_hz=0.0)
    try:
        _, released_t_s = _arm_position_hold(robot, station, drive=drive)
        station.wait_t(released_t_s + 5.0)
        tel = station.telemetry()
    finally:
        station.close()
        robot.close()
    loops = [
        t.loop_us
        for t in tel
        if t.mode == Mode.ARMED and released_t_s + 0.1 < t.t_us * 1e-6 <= released_t_s + 5.0
    ]
    assert len(loops) > 0.95 * 4.9 * LOOP_HZ
    period_us = 1e6 / LOOP_HZ
    mean_us = statistics.fmean(loops)
    assert mean_us <= 0.5 * period_us, f"loop_us mean {mean_us:.1f} us > half of {period_us} us"
    assert max(loops) < period_us  # no iteration overran


def test_one_encoder_killed_and_revived() -> None:
    """``set_encoders(False, "left")`` freezes the left count only; revived it counts on.

    The harness's encoder lines, on the paper's force-driven cart (a robot that rolls on
    whatever the counts say). On the DC robot in the paper's 2-state mode, where no encoder
    is watched, a frozen wheel halves the accelerometer's wheel compensation and the
    back-EMF the drive adds from its speed: the robot fell within about a second of the
    kill (seed 2); the encoder watch guards position hold only.
    """
    robot = SimulatedRobot(
        ensure_firmware(), config=SimConfig(seed=2, motor_model="ideal_force"), fast=True
    )
    station = Station(robot, truth_hz=0.0)
    try:
        station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
        ack = station.set_params(msgspec.structs.replace(msg.Params.defaults(), drive_mode=0))
        assert ack.status == ParamStatus.OK
        assert station.command(Command.ARM).status == CommandStatus.OK  # paper mode: it drifts
        released_t_s = float(robot.wait_event("released", timeout_s=30)["t"])
        station.wait_t(released_t_s + 0.5)
        robot.set_encoders(False, "left")
        status = robot.status()  # simulated time just after the kill
        assert (status["enc_left_on"], status["enc_right_on"]) == (0, 1)
        t_off_s = float(status["t"])
        station.wait_t(t_off_s + 1.0)
        t_still_off_s = float(robot.status()["t"])
        robot.set_encoders(True)
        t_on_s = float(robot.status()["t"])
        station.wait_t(t_on_s + 1.0)
        with pytest.raises(SimError, match="wheel"):
            robot.set_encoders(False, "middle")  # type: ignore[arg-type]
        tel = station.telemetry()
    finally:
        station.close()
        robot.close()
    dead = [t for t in tel if t_off_s + 0.005 < t.t_us * 1e-6 < t_still_off_s]
    assert len({t.enc_left for t in dead}) == 1  # frozen
    assert abs(dead[-1].enc_right - dead[0].enc_right) > 100  # the right wheel rolled on
    alive = [t for t in tel if t.t_us * 1e-6 > t_on_s + 0.005]
    assert abs(alive[-1].enc_left - alive[0].enc_left) > 100
    # Revived, it counts on from the frozen value: no burst for the motion it missed.
    assert abs(alive[0].enc_left - dead[-1].enc_left) < 20
