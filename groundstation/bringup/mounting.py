"""Which way the IMU sits on the robot, found from gravity and the gyro.

Bring-up's first step holds the robot upright, then tilts it forward by hand
(in simulation the scenario socket's hand does it). Gravity alone gives the
mounting: upright, the accelerometer reads ``+g`` along the chip axis that
points robot-up; tilted forward, the reading gains a component along the axis
that points robot-backward (leaning by ``phi`` gives ``a_x = g sin(phi)`` in
the robot frame, and forward is ``phi < 0``). Up and forward name one of the
24 mountings of ``protocol.imu_mount``. The gyro checks the answer: during the
tilt its rate about the robot's left axis integrates to the tilt itself
(``phi_dot = -g_y``), so a chip whose accelerometer and gyro disagree (or a
sideways tilt) is said, not guessed past.

Samples are the raw TELEMETRY counts ``(ax, ay, az, gx, gy, gz)`` in the chip's
frame; the scale factors are the firmware's (``ACCEL_LSB_PER_G``,
``GYRO_LSB_PER_DPS``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from groundstation.errors import BringupError
from protocol.imu_mount import CHIP_AXES, MOUNTS, ImuMount, ImuSample

__all__ = [
    "ACCEL_LSB_PER_G",
    "GYRO_LSB_PER_DPS",
    "MIN_TILT_DEG",
    "MountFinding",
    "find_mount",
]

ACCEL_LSB_PER_G: Final = 16384.0
"""The MPU6050 at +-2 g, as the firmware configures it."""

GYRO_LSB_PER_DPS: Final = 131.0
"""The MPU6050 at +-250 deg/s, as the firmware configures it."""

UPRIGHT_TOLERANCE_DEG: Final = 20.0
"""Upright means gravity within this of one chip axis (a robot on its stand, by eye)."""

MIN_TILT_DEG: Final = 8.0
"""The forward tilt must be at least this, so that noise cannot choose the forward axis."""

SIDEWAYS_TOLERANCE_DEG: Final = 30.0
"""A tilt whose direction is further than this from a chip axis is not forward: said, not used."""

GYRO_AGREEMENT: Final = 0.5
"""The integrated pitch rate must be within this fraction of the tilt the accelerometer saw."""


@dataclass(frozen=True, slots=True)
class MountFinding:
    """What the IMU step found.

    Parameters
    ----------
    mount : ImuMount
        The mounting that explains the readings.
    tilt_deg : float
        The forward tilt between the two still phases, from the accelerometer (deg, > 0).
    gyro_tilt_deg : float or None
        The same tilt from the gyro's pitch rate integrated over the turn (deg), when a
        turn was recorded.
    upright_error_deg : float
        How far gravity was from the up axis while upright (deg).

    """

    mount: ImuMount
    tilt_deg: float
    gyro_tilt_deg: float | None
    upright_error_deg: float

    def line(self) -> str:
        """One line for the user: the mounting and how well the readings support it."""
        gyro = (
            f", the gyro's pitch rate integrates to {self.gyro_tilt_deg:.1f} deg"
            if self.gyro_tilt_deg is not None
            else ""
        )
        return (
            f"IMU mounted {self.mount.name} (code {self.mount.code}): chip "
            f"{_axis_name(self.mount.forward)} forward, {_axis_name(self.mount.up)} up "
            f"(tilted {self.tilt_deg:.1f} deg forward{gyro})"
        )


def find_mount(
    upright: Sequence[ImuSample],
    tilted: Sequence[ImuSample],
    turn: Sequence[tuple[float, ImuSample]] = (),
) -> MountFinding:
    """Find the mounting from still samples upright and tilted forward, and the turn between.

    Parameters
    ----------
    upright, tilted : sequence of ImuSample
        Raw chip-frame samples (counts) while the robot stands still upright, then
        still while tilted forward. Each is averaged.
    turn : sequence of (t_s, ImuSample)
        Samples with their time (s) while it is tilted, for the gyro's check; empty to
        skip the check.

    Returns
    -------
    MountFinding
        The mounting and the figures that support it.

    Raises
    ------
    BringupError
        No samples, not upright, a tilt too small or not forward, the accelerometer not
        reading 1 g, or a gyro that turned the other way (one line saying which).

    """
    if not upright or not tilted:
        raise BringupError("the IMU step has no samples (is telemetry arriving?)")
    a_up = _mean_accel(upright)
    a_tilt = _mean_accel(tilted)
    g = _norm(a_up)
    if not 0.8 <= g <= 1.2:
        raise BringupError(
            f"the accelerometer reads {g:.2f} g at rest, not 1 g: check the chip and its range"
        )
    up, upright_error = _nearest_axis(a_up)
    if upright_error > UPRIGHT_TOLERANCE_DEG:
        raise BringupError(
            f"the robot is not upright: gravity is {upright_error:.0f} deg from the nearest chip "
            "axis; stand it up and start again"
        )
    tilt_deg = math.degrees(_angle(a_up, a_tilt))
    if tilt_deg < MIN_TILT_DEG:
        raise BringupError(
            f"the robot tilted only {tilt_deg:.1f} deg; tilt it at least {MIN_TILT_DEG:.0f} deg "
            "forward and hold it still"
        )
    # the part of the tilted reading across the up axis points robot-backward
    delta = [a_tilt[i] - a_up[i] for i in range(3)]
    delta[abs(up) - 1] = 0.0
    backward, sideways = _nearest_axis(delta)
    if sideways > SIDEWAYS_TOLERANCE_DEG:
        raise BringupError(
            f"the tilt was {sideways:.0f} deg away from any chip axis: tilt the robot straight "
            "forward (the way it drives), not sideways"
        )
    mount = _mount(forward=-backward, up=up)
    # phi grows backward, so a forward tilt integrates phi_dot to minus the tilt
    gyro_tilt = -_phi_change_deg(mount, turn, _mean_gyro(upright)) if turn else None
    if gyro_tilt is not None and abs(gyro_tilt - tilt_deg) > GYRO_AGREEMENT * tilt_deg:
        raise BringupError(
            f"the gyro disagrees with the accelerometer: it turned {gyro_tilt:.1f} deg forward "
            f"while gravity moved {tilt_deg:.1f} deg (a chip whose gyro axes differ from its "
            "accelerometer's, or a turn that was not straight forward)"
        )
    return MountFinding(mount, tilt_deg, gyro_tilt, upright_error)


def _mean_accel(samples: Sequence[ImuSample]) -> tuple[float, float, float]:
    n = float(len(samples))
    return (
        sum(s[0] for s in samples) / n / ACCEL_LSB_PER_G,
        sum(s[1] for s in samples) / n / ACCEL_LSB_PER_G,
        sum(s[2] for s in samples) / n / ACCEL_LSB_PER_G,
    )


def _mean_gyro(samples: Sequence[ImuSample]) -> ImuSample:
    n = float(len(samples))
    return (0.0, 0.0, 0.0, *(sum(s[3 + i] for s in samples) / n for i in range(3)))  # type: ignore[return-value]


def _phi_change_deg(
    mount: ImuMount, turn: Sequence[tuple[float, ImuSample]], still: ImuSample
) -> float:
    """Integral of phi_dot (deg) over the turn: phi_dot = -(rate about the robot's left axis).

    ``still`` is the gyro's reading at rest (its zero-rate offset, up to 20 deg/s on an
    uncalibrated MPU6050), taken off each sample before the integral.
    """
    offset = mount.to_robot(still)[4]
    total = 0.0
    for (t0, s0), (t1, s1) in itertools.pairwise(turn):
        rate0 = -(mount.to_robot(s0)[4] - offset) / GYRO_LSB_PER_DPS
        rate1 = -(mount.to_robot(s1)[4] - offset) / GYRO_LSB_PER_DPS
        total += 0.5 * (rate0 + rate1) * (t1 - t0)
    return total


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(sum(x * x for x in v))


def _angle(a: Sequence[float], b: Sequence[float]) -> float:
    cos = sum(x * y for x, y in zip(a, b, strict=True)) / (_norm(a) * _norm(b))
    return math.acos(max(-1.0, min(1.0, cos)))


def _nearest_axis(v: Sequence[float]) -> tuple[int, float]:
    """The signed chip axis (+1..+3, -1..-3) nearest to ``v``, and the angle to it (deg)."""
    i = max(range(3), key=lambda k: abs(v[k]))
    n = _norm(v)
    if n == 0.0:
        return i + 1, 90.0
    return (i + 1) * (1 if v[i] > 0 else -1), math.degrees(math.acos(min(1.0, abs(v[i]) / n)))


def _mount(*, forward: int, up: int) -> ImuMount:
    for mount in MOUNTS:
        if mount.forward == forward and mount.up == up:
            return mount
    raise AssertionError(f"no mounting has forward {forward} and up {up}")  # perpendicular: never


def _axis_name(axis: int) -> str:
    return ("+" if axis > 0 else "-") + CHIP_AXES[abs(axis) - 1].upper()
