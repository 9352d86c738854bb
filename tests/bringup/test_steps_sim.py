"""Bring-up's IMU, gyro and loop steps on the real firmware, the simulated chip mounted wrong."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from groundstation.bringup.steps import SimHand, calibrate_step, imu_step, loop_timing_step
from groundstation.bringup.watch import TelemetryWatch
from groundstation.session import Session
from groundstation.sim import SimConfig, SimulatedRobot

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@contextmanager
def _bench(imu_mount: str) -> Iterator[tuple[Session, TelemetryWatch, SimHand]]:
    """The DC robot held upright, its chip mounted ``imu_mount``, the firmware not told."""
    config = SimConfig(motor_model="dc", hold=True, tilt_deg=0.0, imu_mount=imu_mount)
    with SimulatedRobot(config=config, seed=4) as robot:
        session = Session(robot.port)
        watch = TelemetryWatch()
        session.add_listener(watch)
        session.start()
        try:
            yield session, watch, SimHand(robot)
        finally:
            session.close()


@pytest.mark.parametrize(
    "imu_mount", ["standard", "x_backward", "upside_down", "y_forward_z_up", "z_backward_x_up"]
)
def test_the_imu_step_finds_how_the_chip_is_mounted(imu_mount: str) -> None:
    with _bench(imu_mount) as (session, watch, hand):
        result, found = imu_step(session, watch, hand)
    assert found is not None, result.line
    assert found.mount.name == imu_mount
    # the hand turned it 15 deg; gravity and the gyro both say so
    assert found.tilt_deg == pytest.approx(15.0, abs=1.0)
    assert found.gyro_tilt_deg == pytest.approx(15.0, abs=1.5)
    if imu_mount == "standard":
        assert (result.verdict, result.fix) == ("pass", "")
    else:
        assert result.verdict == "fixed"
        assert result.fix.startswith(f'set [wiring] imu_mount = "{imu_mount}"')


def test_gyro_calibration_and_loop_timing_pass_on_a_still_robot() -> None:
    with _bench("standard") as (session, watch, hand):
        gyro = calibrate_step(session, watch, hand)
        loop = loop_timing_step(session, watch, seconds=2.0)
    assert gyro.verdict == "pass", gyro.line
    assert abs(float(gyro.values["rate_dps"])) < 0.1  # type: ignore[arg-type]
    assert loop.verdict == "pass", loop.line
    assert loop.values["overruns"] == 0
    assert loop.values["frames_lost"] == 0
    # disarmed, the loop does its sensing and telemetry: well within the period
    assert 100 < float(loop.values["loop_us_mean"]) < 1000  # type: ignore[arg-type]
