"""The bring-up steps that watch the robot while a hand moves it: IMU, gyro, loop timing.

Each step returns a ``StepResult``: a verdict, the one line that says what was
found, and, when it failed, the fix. A ``Hand`` does to the robot what the
step needs (stand it upright, tilt it forward): in simulation the scenario
socket's hand (``SimHand``), on a real robot the user, prompted
(``groundstation.bringup.prompt``).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

from groundstation.bringup.mounting import MountFinding, find_mount
from groundstation.bringup.watch import Sample, TelemetryWatch
from groundstation.errors import BringupError
from protocol.imu_mount import ImuSample
from protocol.messages import Params
from protocol.spec import Mode

if TYPE_CHECKING:
    from groundstation.session import Session
    from groundstation.sim._robot import SimulatedRobot

__all__ = [
    "FORWARD_TILT_DEG",
    "Hand",
    "SimHand",
    "StepResult",
    "calibrate_step",
    "imu_sample",
    "imu_step",
    "loop_timing_step",
    "refuse_armed",
    "robot_params",
]

Verdict = Literal["pass", "fail", "fixed"]
"""``fixed``: a mistake was found and its fix is known (written with ``--write``)."""

FORWARD_TILT_DEG = 15.0
"""How far the IMU step tilts the robot forward (by hand: about this much)."""

STILL_S = 0.5
"""How long each still phase is averaged."""

TURN_S = 1.5
"""How long the simulated hand takes for the forward tilt."""

CALIBRATION_TIMEOUT_S = 10.0
"""The firmware restarts calibration while the robot moves; this long still is given up on."""

LOOP_FAIL_FRACTION = 0.9
"""A loop whose p99 iteration takes more of the period than this is one heavy frame from an
overrun: bring-up fails it (the firmware's own budget, 50 %, is checked by its benchmark)."""


@dataclass(frozen=True, slots=True)
class StepResult:
    """One step's outcome.

    Parameters
    ----------
    name : str
        The step (``imu``, ``gyro``, ``loop``, ...).
    verdict : Verdict
        ``pass``, ``fail`` or ``fixed``.
    line : str
        What was found, one line.
    fix : str
        What to do about it (empty when it passed).
    values : dict
        The step's figures, for ``--json`` and the robot file.

    """

    name: str
    verdict: Verdict
    line: str
    fix: str = ""
    values: dict[str, object] = field(default_factory=dict)


class Hand(Protocol):
    """Whoever moves the robot for a step."""

    def stand_upright(self) -> None:
        """Hold the robot upright and still (wheels on the ground or off)."""

    def tilt_forward(self, tilt_deg: float) -> None:
        """Tilt it forward by about ``tilt_deg`` from upright, smoothly, and hold it there."""

    def lift_wheels(self) -> None:
        """Hold the robot upright in the air (or on a stand), both wheels free."""

    def guide_on_floor(self) -> bool:
        """Hold it upright on the floor, loosely, letting the wheels roll it along.

        Returns False when this hand cannot (the user is then asked to roll it by hand).
        """

    def roll_forward(self) -> None:
        """Roll the robot forward on the floor by hand, about one wheel turn, and stop."""


class SimHand:
    """The simulator's scenario hand (``hold DEG S``): upright is phi = 0, forward phi < 0."""

    def __init__(self, robot: SimulatedRobot, *, turn_s: float = TURN_S) -> None:
        self._robot = robot
        self._turn_s = turn_s

    def stand_upright(self) -> None:
        """Hold the body upright at once (the firmware sees it as a hand would put it)."""
        self._robot.hold(0.0)

    def tilt_forward(self, tilt_deg: float) -> None:
        """Turn the held body forward to ``-tilt_deg`` over ``turn_s`` simulated seconds."""
        self._robot.hold(-tilt_deg, over_s=self._turn_s)

    def lift_wheels(self) -> None:
        """Lift the body upright, each wheel free on its own motor."""
        self._robot.lift(0.0)

    def guide_on_floor(self) -> bool:
        """Put it down upright, the pitch held by hand, the wheels rolling it (``guide``)."""
        self._robot.release()
        self._robot.guide(0.0)
        return True

    def roll_forward(self) -> None:
        """Not needed: the simulator's hand guides the robot on the floor instead."""
        raise BringupError("the simulator's hand guides the robot on the floor instead")


def imu_step(
    session: Session, watch: TelemetryWatch, hand: Hand, *, tilt_deg: float = FORWARD_TILT_DEG
) -> tuple[StepResult, MountFinding | None]:
    """Find how the IMU is mounted: still upright, tilted forward, still again.

    Parameters
    ----------
    session : Session
        The connected robot (any mode but ARMED: the motors stay off).
    watch : TelemetryWatch
        A listener of ``session``.
    hand : Hand
        Who tilts it.
    tilt_deg : float
        How far forward.

    Returns
    -------
    StepResult, MountFinding or None
        The verdict compares the mounting found with the robot's ``imu_mount``; the
        finding is ``None`` when the readings did not say.

    """
    refuse_armed(session)
    hand.stand_upright()
    watch.collect(0.2)  # let the hand's placement settle out of the window
    upright = _imu(watch.collect(STILL_S))
    watch.start()
    hand.tilt_forward(tilt_deg)  # a user's turn happens before this returns, the sim's after
    turn = watch.collect(TURN_S + 0.5, fresh=False)
    tilted = _imu(watch.collect(STILL_S))
    hand.stand_upright()
    try:
        found = find_mount(upright, tilted, [(s.t_s, imu_sample(s)) for s in turn])
    except BringupError as exc:
        return StepResult("imu", "fail", f"IMU: {exc}", "repeat the step as it says"), None
    current = int(robot_params(session).imu_mount)
    values: dict[str, object] = {
        "imu_mount": found.mount.name,
        "imu_mount_code": found.mount.code,
        "tilt_deg": round(found.tilt_deg, 2),
        "gyro_tilt_deg": None if found.gyro_tilt_deg is None else round(found.gyro_tilt_deg, 2),
    }
    if found.mount.code == current:
        return StepResult("imu", "pass", found.line(), values=values), found
    fix = f'set [wiring] imu_mount = "{found.mount.name}" (the robot has code {current})'
    return StepResult("imu", "fixed", found.line(), fix, values), found


def calibrate_step(session: Session, watch: TelemetryWatch, hand: Hand) -> StepResult:
    """Calibrate the gyro with the robot still and upright, and report its bias.

    The firmware averages the gyro while the robot is still (and starts over when it
    moves); the step waits for READY and reads the bias the Kalman filter starts from.
    """
    refuse_armed(session)
    hand.stand_upright()
    result = session.calibrate()
    if result.outcome != "ok":
        return StepResult("gyro", "fail", f"gyro calibration refused: {result.reason}", "")
    deadline = time.monotonic() + CALIBRATION_TIMEOUT_S
    seen_calibrating = False
    while time.monotonic() < deadline:
        latest = watch.wait_latest(timeout_s=5.0).telemetry
        if latest.mode == Mode.CALIBRATING:
            seen_calibrating = True
        elif seen_calibrating and latest.mode == Mode.READY:
            after = watch.collect(STILL_S)
            bias = statistics.fmean(s.telemetry.kf_bias_dps for s in after)
            rate = statistics.fmean(
                s.telemetry.gyro_rate_dps - s.telemetry.kf_bias_dps for s in after
            )
            line = f"gyro calibrated: bias {bias:+.2f} deg/s, still rate after it {rate:+.3f} deg/s"
            values: dict[str, object] = {"bias_dps": round(bias, 3), "rate_dps": round(rate, 4)}
            if abs(rate) > 0.5:
                return StepResult(
                    "gyro", "fail", line, "keep the robot still and calibrate again", values
                )
            return StepResult("gyro", "pass", line, values=values)
        time.sleep(0.05)
    return StepResult(
        "gyro",
        "fail",
        f"gyro calibration did not finish in {CALIBRATION_TIMEOUT_S:g} s",
        "the robot moved during calibration: hold it still (or put it on a stand) and retry",
    )


def loop_timing_step(
    session: Session, watch: TelemetryWatch, *, seconds: float = 2.0
) -> StepResult:
    """The control loop's time per iteration and the link's losses over ``seconds``."""
    refuse_armed(session)
    before = session.link_stats()
    window = watch.collect(seconds)
    after = session.link_stats()
    if not window:
        return StepResult("loop", "fail", "no telemetry to time the loop by", "check the link")
    loop_hz = int(robot_params(session).loop_hz)
    period_us = 1e6 / loop_hz
    loops = sorted(s.telemetry.loop_us for s in window)
    mean = statistics.fmean(loops)
    p99 = loops[min(len(loops) - 1, int(0.99 * len(loops)))]
    overruns = (window[-1].telemetry.overruns - window[0].telemetry.overruns) % 65536
    lost = after.lost - before.lost
    expected = seconds * loop_hz
    line = (
        f"loop {mean:.0f} us mean, {p99} us p99 of {period_us:.0f} us "
        f"({100 * p99 / period_us:.0f} %), {overruns} overruns; link {len(window)} frames "
        f"in {seconds:g} s (expected ~{expected:.0f}), {lost} lost"
    )
    values: dict[str, object] = {
        "loop_us_mean": round(mean, 1),
        "loop_us_p99": p99,
        "period_us": period_us,
        "overruns": overruns,
        "frames_lost": lost,
    }
    if overruns or p99 > period_us * LOOP_FAIL_FRACTION:
        return StepResult(
            "loop", "fail", line, "lower loop_hz or remove work from the loop", values
        )
    if lost:
        return StepResult(
            "loop", "fail", line, "frames were lost: check the cable and the baud rate", values
        )
    return StepResult("loop", "pass", line, values=values)


def robot_params(session: Session, *, timeout_s: float = 3.0) -> Params:
    """The parameters the robot runs, asked for (PARAM_GET) when not known yet.

    Raises
    ------
    BringupError
        The robot did not answer in ``timeout_s``.

    """
    applied = session.params_state().applied
    if applied is not None:
        return applied
    session.request_params()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        applied = session.params_state().applied
        if applied is not None:
            return applied
        time.sleep(0.02)
    raise BringupError(f"the robot did not report its parameters in {timeout_s:g} s")


def refuse_armed(session: Session) -> None:
    """Raise ``BringupError`` when the robot is ARMED: bring-up moves it with the motors off."""
    latest = session.latest()
    if latest is not None and latest.mode == Mode.ARMED:
        raise BringupError("the robot is ARMED: disarm it before bring-up (the motors must be off)")


def imu_sample(sample: Sample) -> ImuSample:
    """A frame's raw accelerometer and gyro counts in the chip's frame."""
    t = sample.telemetry
    return (float(t.ax), float(t.ay), float(t.az), float(t.gx), float(t.gy), float(t.gz))


def _imu(samples: list[Sample]) -> list[ImuSample]:
    return [imu_sample(s) for s in samples]
