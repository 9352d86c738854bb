"""Bring-up from start to verdict: connect, run the steps in order, report, write the fixes.

``run_bringup`` is the body of ``groundstation bringup``: on ``--sim`` it
starts the simulated robot of the robot file (its ``[sim.miswire]`` mistakes
included, the firmware not told) held upright by the scenario hand; on
``--serial`` it talks to the real robot and asks the user to move it. Each
step's line is printed as it ends; ``--write`` puts what was found into the
robot file's ``[wiring]`` (confirmed only when the IMU and the wheels were found
and no step failed).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from groundstation.bringup.steps import (
    Hand,
    SimHand,
    StepResult,
    calibrate_step,
    imu_step,
    loop_timing_step,
    robot_params,
)
from groundstation.bringup.watch import TelemetryWatch
from groundstation.bringup.wheel_step import wheels_step
from protocol.imu_mount import MOUNTS_BY_CODE

if TYPE_CHECKING:
    from groundstation.robot import Robot
    from groundstation.session import Session

__all__ = ["BringupReport", "run_bringup"]


@dataclass(frozen=True, slots=True)
class BringupReport:
    """Every step's result and the ``[wiring]`` they add up to."""

    steps: tuple[StepResult, ...]
    wiring: dict[str, str | bool]

    @property
    def ok(self) -> bool:
        """Every step passed or found its fix."""
        return all(step.verdict != "fail" for step in self.steps)

    def lines(self) -> list[str]:
        """The whole report: one line per step, then ``summary()``."""
        return [_step_line(step) for step in self.steps] + self.summary()

    def summary(self) -> list[str]:
        """What to do (each fix), what was found, and what was not checked."""
        out = [f"fix ({step.name}): {step.fix}" for step in self.steps if step.fix]
        if not self.ok:
            out.append("bring-up did not finish: fix what failed and run it again")
            return out
        found = ", ".join(f"{k} = {v!r}" for k, v in self.wiring.items())
        out.append(f"wiring found: {found}" if found else "wiring found: nothing to change")
        return out


def _step_line(step: StepResult) -> str:
    return f"{step.name:6s} {step.verdict.upper():5s} {step.line}"


def run_steps(
    session: Session, hand: Hand, *, progress: Callable[[str], None] = print
) -> BringupReport:
    """Run the steps in order on a connected, disarmed robot."""
    watch = TelemetryWatch()
    session.add_listener(watch)
    try:
        steps: list[StepResult] = []
        imu, found = imu_step(session, watch, hand)
        progress(_step_line(imu))
        steps.append(imu)
        gyro = calibrate_step(session, watch, hand)
        progress(_step_line(gyro))
        steps.append(gyro)
        # the guided drive reads the accelerometer through the mounting just found (or, when
        # the IMU step failed, the one the robot has)
        mount = (
            found.mount if found is not None else MOUNTS_BY_CODE[robot_params(session).imu_mount]
        )
        wheels, fixes = wheels_step(session, watch, hand, mount=mount)
        progress(_step_line(wheels))
        steps.append(wheels)
        loop = loop_timing_step(session, watch)
        progress(_step_line(loop))
        steps.append(loop)
    finally:
        session.remove_listener(watch)
    wiring: dict[str, str | bool] = {}
    if found is not None:
        wiring["imu_mount"] = found.mount.name
    if fixes is not None:
        for side, fix in fixes.items():
            wiring[f"motor_{side}_reversed"] = fix.motor_reversed
            wiring[f"encoder_{side}_reversed"] = fix.encoder_reversed
    report = BringupReport(tuple(steps), wiring)
    # confirmed: every part of the wiring was checked on this robot and nothing failed
    if report.ok and found is not None and fixes is not None:
        wiring["confirmed"] = True
    return report


@contextlib.contextmanager
def _simulated(robot: Robot, *, seed: int) -> Iterator[tuple[Session, Hand]]:
    from groundstation.session import Session
    from groundstation.sim._robot import SimConfig, SimulatedRobot

    config = SimConfig.from_robot(robot, hold=True, tilt_deg=0.0)
    with SimulatedRobot(config=config, seed=seed) as sim:
        session = Session(sim.port)
        session.start()
        try:
            yield session, SimHand(sim)
        finally:
            session.close()


@contextlib.contextmanager
def _serial(port: str, hand: Hand) -> Iterator[tuple[Session, Hand]]:
    from groundstation.session import Session

    session = Session(port)
    session.start()
    try:
        yield session, hand
    finally:
        session.close()


def run_bringup(
    robot: Robot,
    *,
    serial_port: str | None,
    hand: Hand,
    write: bool,
    seed: int = 1,
    progress: Callable[[str], None] = print,
) -> BringupReport:
    """Bring up the robot on ``serial_port`` (``None``: the simulated robot of ``robot``).

    Raises
    ------
    BringupError
        A step could not run (the robot ARMED, no telemetry).
    LinkError, SimError
        The robot cannot be reached or the simulator not started.
    RobotFileError
        ``write`` and the found wiring does not make a valid file (nothing written).

    """
    opened = _simulated(robot, seed=seed) if serial_port is None else _serial(serial_port, hand)
    with opened as (session, step_hand):
        report = run_steps(session, step_hand, progress=progress)
    if write and report.wiring:
        from groundstation.bringup.robot_file import write_wiring

        write_wiring(robot.path, report.wiring)
        progress(f"wrote [wiring] to {robot.path}")
    return report
