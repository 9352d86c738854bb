"""Bring-up's motors-and-encoders step: each motor alone, then a direction not from a motor.

In the air (``Hand.lift_wheels``) each motor is driven alone by the firmware's
motor test (COMMAND MOTOR_TEST_LEFT/RIGHT, repeated every ``KEEPALIVE_S`` while
the duty ramps to ``TOP_DUTY``; the robot stops the wheel by itself 250 ms after
the last one, so a station that goes away stops it). That tells which encoder
the motor turns, whether its count rises with a forward duty, the breakaway
duty and the free-running speed. The direction of the robot itself comes from
the floor: the hand guides it upright while each motor in turn drives it
(``Hand.guide_on_floor``; the accelerometer, through the mounting the IMU step
found, feels which way it went), or, when the hand cannot, the user rolls it
forward (``Hand.roll_forward``) and the encoders' signs say it.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Final

from groundstation.bringup.mounting import ACCEL_LSB_PER_G
from groundstation.bringup.steps import Hand, StepResult, imu_sample, robot_params
from groundstation.bringup.watch import Sample, TelemetryWatch
from groundstation.bringup.wheels import (
    MotorRun,
    Side,
    WheelFix,
    WheelSample,
    analyse_motor_run,
    analyse_roll,
    wheel_fix,
)
from groundstation.errors import BringupError
from protocol.imu_mount import STANDARD, ImuMount
from protocol.spec import Command, Mode, WiringFlag

if TYPE_CHECKING:
    from groundstation.session import Session

__all__ = ["DRIVE_DUTY", "TOP_DUTY", "wheels_step"]

TOP_DUTY: Final = 0.3
"""The motor test's top duty: well above a gear motor's breakaway (~0.07), far below full."""

RAMP_S: Final = 1.5
"""How long the duty takes from 0 to ``TOP_DUTY``."""

TOP_S: Final = 0.5
"""How long it stays at the top (the free-running speed is measured there)."""

DRIVE_DUTY: Final = 0.3
"""The duty that drives the guided robot along the floor."""

DRIVE_S: Final = 0.4
"""How long each motor drives it (a few cm)."""

KEEPALIVE_S: Final = 0.05
"""How often the motor test is repeated (the robot stops it 250 ms after the last one)."""

G_MPS2: Final = 9.81

_SIDES: Final[tuple[Side, Side]] = ("left", "right")


def _command(side: Side) -> Command:
    return Command.MOTOR_TEST_LEFT if side == "left" else Command.MOTOR_TEST_RIGHT


def _drive(session: Session, side: Side, duty_at: Callable[[float], float], seconds: float) -> None:
    """Repeat the motor test for ``seconds``, its duty ``duty_at(t)`` (t in s from now)."""
    start = time.monotonic()
    while (t := time.monotonic() - start) < seconds:
        result = session.command(_command(side), arg=float(duty_at(t)))
        if not result.ok:
            raise BringupError(f"the robot refused the motor test: {result.reason}")
        time.sleep(KEEPALIVE_S)


def _stop(session: Session, side: Side) -> None:
    session.command(_command(side), arg=0.0)


def _wheel_samples(samples: list[Sample]) -> list[WheelSample]:
    return [
        WheelSample(
            s.t_s,
            s.telemetry.duty_left,
            s.telemetry.duty_right,
            s.telemetry.enc_left,
            s.telemetry.enc_right,
        )
        for s in samples
    ]


def _motor_run(session: Session, watch: TelemetryWatch, side: Side, enc_cpr: int) -> MotorRun:
    watch.start()
    try:
        _drive(session, side, lambda t: TOP_DUTY * min(1.0, t / RAMP_S), RAMP_S + TOP_S)
    finally:
        _stop(session, side)
    samples = watch.collect(0.05, fresh=False)
    return analyse_motor_run(side, _wheel_samples(samples), enc_cpr=enc_cpr)


def _moved_forward(
    session: Session, watch: TelemetryWatch, side: Side, mount: ImuMount
) -> tuple[bool, float]:
    """Drive the guided robot with ``side``'s motor; the speed (m/s) the accelerometer felt."""
    rest = watch.collect(0.2)
    a0 = sum(mount.to_robot(imu_sample(s))[0] for s in rest) / len(rest)
    watch.start()
    try:
        _drive(session, side, lambda _t: DRIVE_DUTY, DRIVE_S)
    finally:
        _stop(session, side)
    driven = [
        s
        for s in watch.collect(0.05, fresh=False)
        if s.telemetry.duty_left or s.telemetry.duty_right
    ]
    if len(driven) < 10:
        raise BringupError(f"the {side} motor did not drive the robot on the floor")
    speed = 0.0
    for prev, cur in itertools.pairwise(driven):
        a = (mount.to_robot(imu_sample(cur))[0] - a0) / ACCEL_LSB_PER_G * G_MPS2
        speed += a * (cur.t_s - prev.t_s)
    return speed > 0.0, speed


def _wait_motors_off(watch: TelemetryWatch, *, timeout_s: float = 10.0) -> None:
    """Wait out a calibration (the robot calibrates at boot); refuse ARMED and FAULT."""
    deadline = time.monotonic() + timeout_s
    while True:
        mode = watch.wait_latest(timeout_s=5.0).telemetry.mode
        if mode in (Mode.READY, Mode.DISARMED):
            return
        if mode != Mode.CALIBRATING or time.monotonic() > deadline:
            name = Mode(mode).name if mode in tuple(Mode) else str(mode)
            raise BringupError(
                f"the motor test needs the robot READY or DISARMED, motors off (it is {name})"
            )
        time.sleep(0.05)


def wheels_step(
    session: Session,
    watch: TelemetryWatch,
    hand: Hand,
    *,
    mount: ImuMount = STANDARD,
) -> tuple[StepResult, dict[Side, WheelFix] | None]:
    """Check both motors and encoders; ``mount`` is the IMU's (from the IMU step).

    Returns
    -------
    StepResult, dict or None
        The verdict, and each wheel's flags (``None`` when they could not be found).

    """
    _wait_motors_off(watch)
    applied = robot_params(session)
    reversed_bits = int(applied.wiring_reversed)
    flags = {
        "left": (
            bool(reversed_bits & WiringFlag.MOTOR_LEFT),
            bool(reversed_bits & WiringFlag.ENCODER_LEFT),
        ),
        "right": (
            bool(reversed_bits & WiringFlag.MOTOR_RIGHT),
            bool(reversed_bits & WiringFlag.ENCODER_RIGHT),
        ),
    }
    try:
        hand.lift_wheels()
        runs = {side: _motor_run(session, watch, side, int(applied.enc_cpr)) for side in _SIDES}
        fixes: dict[Side, WheelFix] = {}
        if hand.guide_on_floor():
            for side in _SIDES:
                forward, _speed = _moved_forward(session, watch, side, mount)
                motor_flag, encoder_flag = flags[side]
                fixes[side] = wheel_fix(
                    runs[side],
                    moved_forward=forward,
                    motor_flag=motor_flag,
                    encoder_flag=encoder_flag,
                )
        else:
            watch.start()
            hand.roll_forward()
            rolled = _wheel_samples(watch.collect(0.3, fresh=False))
            roll = analyse_roll(rolled[0], rolled[-1])
            for side in _SIDES:
                motor_flag, encoder_flag = flags[side]
                fixes[side] = wheel_fix(
                    runs[side], roll=roll, motor_flag=motor_flag, encoder_flag=encoder_flag
                )
    except BringupError as exc:
        return StepResult("wheels", "fail", f"motors: {exc}", "repeat the step as it says"), None
    finally:
        hand.stand_upright()
    values: dict[str, object] = {}
    for side in _SIDES:
        values[f"motor_{side}_reversed"] = fixes[side].motor_reversed
        values[f"encoder_{side}_reversed"] = fixes[side].encoder_reversed
        values[f"breakaway_duty_{side}"] = round(runs[side].breakaway_duty, 3)
        values[f"free_speed_rad_s_{side}"] = round(runs[side].speed_rad_s, 2)
    line = "; ".join(fixes[side].line() for side in _SIDES) + (
        f" (breakaway duty {runs['left'].breakaway_duty:.3f} / {runs['right'].breakaway_duty:.3f}, "
        f"{runs['left'].speed_rad_s:.1f} / {runs['right'].speed_rad_s:.1f} rad/s free at duty "
        f"{TOP_DUTY:g})"
    )
    wrong = [f for f in fixes.values() if f.motor_was_wrong or f.encoder_was_wrong]
    if not wrong:
        return StepResult("wheels", "pass", line, values=values), fixes
    fix = ", ".join(
        f"{key} = {'true' if values[key] else 'false'}"
        for f in wrong
        for key, bad in (
            (f"motor_{f.side}_reversed", f.motor_was_wrong),
            (f"encoder_{f.side}_reversed", f.encoder_was_wrong),
        )
        if bad
    )
    return StepResult("wheels", "fixed", line, f"set [wiring] {fix}", values), fixes
