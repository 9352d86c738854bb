"""The IMU step's mounting finder on readings made by each of the 24 mountings."""

from __future__ import annotations

import math
import random

import pytest

from groundstation.bringup.mounting import ACCEL_LSB_PER_G, GYRO_LSB_PER_DPS, find_mount
from groundstation.errors import BringupError
from protocol.imu_mount import MOUNTS, ImuMount, ImuSample, mount_named

RNG_SEED = 7


def _chip(mount: ImuMount, phi_deg: float, phi_dot_dps: float, rng: random.Random) -> ImuSample:
    """What ``mount``'s chip reads (counts) at tilt phi (backward positive), with noise."""
    phi = math.radians(phi_deg)
    robot = (
        math.sin(phi) * ACCEL_LSB_PER_G,
        0.0,
        math.cos(phi) * ACCEL_LSB_PER_G,
        0.0,
        -phi_dot_dps * GYRO_LSB_PER_DPS,  # the firmware's phi_dot = -g_y
        0.0,
    )
    chip = mount.to_chip(robot)
    # the MPU6050's noise at 500 Hz: ~6 mg RMS, ~0.05 deg/s
    return tuple(  # type: ignore[return-value]
        round(v + rng.gauss(0.0, 100.0 if i < 3 else 7.0)) for i, v in enumerate(chip)
    )


def _session(
    mount: ImuMount, tilt_deg: float, *, gyro_sign: float = 1.0
) -> tuple[list[ImuSample], list[ImuSample], list[tuple[float, ImuSample]]]:
    """Upright for 0.5 s, a forward tilt by ``tilt_deg`` over 1 s, still for 0.5 s (500 Hz)."""
    rng = random.Random(RNG_SEED)
    upright = [_chip(mount, 0.0, 0.0, rng) for _ in range(250)]
    turn: list[tuple[float, ImuSample]] = []
    for k in range(501):
        t = k / 500.0
        # a smooth turn: phi = -tilt (1 - cos(pi t)) / 2
        phi = -tilt_deg * (1.0 - math.cos(math.pi * t)) / 2.0
        phi_dot = -tilt_deg * math.pi * math.sin(math.pi * t) / 2.0
        turn.append((t, _chip(mount, phi, gyro_sign * phi_dot, rng)))
    tilted = [_chip(mount, -tilt_deg, 0.0, rng) for _ in range(250)]
    return upright, tilted, turn


@pytest.mark.parametrize("mount", MOUNTS, ids=[m.name for m in MOUNTS])
def test_each_mounting_is_found_from_gravity_and_checked_by_the_gyro(mount: ImuMount) -> None:
    upright, tilted, turn = _session(mount, 15.0)
    found = find_mount(upright, tilted, turn)
    assert found.mount == mount
    assert found.tilt_deg == pytest.approx(15.0, abs=0.3)
    assert found.gyro_tilt_deg == pytest.approx(15.0, abs=0.3)
    assert found.upright_error_deg < 1.0
    assert mount.name in found.line()


def test_the_finding_says_which_chip_axes_point_where() -> None:
    found = find_mount(*_session(mount_named("x_backward"), 12.0))
    assert found.line().startswith("IMU mounted x_backward (code ")
    assert "chip -X forward, +Z up" in found.line()


def test_a_tilt_too_small_is_refused_not_guessed() -> None:
    upright, tilted, turn = _session(mount_named("standard"), 3.0)
    with pytest.raises(BringupError, match=r"tilted only 3\.\d deg; tilt it at least 8 deg"):
        find_mount(upright, tilted, turn)


def test_a_robot_lying_down_is_not_upright() -> None:
    rng = random.Random(1)
    standard = mount_named("standard")
    lying = [_chip(standard, 35.0, 0.0, rng) for _ in range(100)]
    tilted = [_chip(standard, 15.0, 0.0, rng) for _ in range(100)]
    with pytest.raises(BringupError, match=r"not upright: gravity is 35 deg"):
        find_mount(lying, tilted)


def test_a_sideways_tilt_is_said() -> None:
    rng = random.Random(2)
    standard = mount_named("standard")
    upright = [_chip(standard, 0.0, 0.0, rng) for _ in range(100)]
    # 15 deg about the diagonal of forward and left: 45 deg from either axis
    s = math.sin(math.radians(15.0)) / math.sqrt(2.0) * ACCEL_LSB_PER_G
    c = math.cos(math.radians(15.0)) * ACCEL_LSB_PER_G
    tilted: list[ImuSample] = [(-s, s, c, 0.0, 0.0, 0.0)] * 100
    with pytest.raises(BringupError, match=r"45 deg away from any chip axis.*not sideways"):
        find_mount(upright, tilted)


def test_a_gyro_turning_the_other_way_is_said() -> None:
    upright, tilted, turn = _session(mount_named("standard"), 15.0, gyro_sign=-1.0)
    with pytest.raises(BringupError, match=r"gyro disagrees.*turned -15\.\d deg forward"):
        find_mount(upright, tilted, turn)


def test_no_telemetry_and_a_broken_accelerometer_are_one_line_each() -> None:
    with pytest.raises(BringupError, match="no samples"):
        find_mount([], [])
    dead: list[ImuSample] = [(0.0, 0.0, 3000.0, 0.0, 0.0, 0.0)] * 10
    with pytest.raises(BringupError, match=r"reads 0\.18 g at rest, not 1 g"):
        find_mount(dead, dead)


def test_the_gyros_zero_rate_offset_does_not_count_as_a_turn() -> None:
    mount = mount_named("y_forward_z_up")
    upright, tilted, turn = _session(mount, 15.0)
    # an uncalibrated chip: 4 deg/s on each of its axes at rest (the MPU6050 allows 20)
    offset = 4.0 * GYRO_LSB_PER_DPS

    def biased(s: ImuSample) -> ImuSample:
        return (s[0], s[1], s[2], s[3] + offset, s[4] + offset, s[5] + offset)

    found = find_mount(
        [biased(s) for s in upright],
        [biased(s) for s in tilted],
        [(t, biased(s)) for t, s in turn],
    )
    assert found.mount == mount
    assert found.gyro_tilt_deg == pytest.approx(15.0, abs=0.3)  # 6 deg more without the offset
