"""The 24 ways the MPU6050 chip can sit on the robot, axis-aligned: names, codes, axis maps.

This module owns the mounting table. The firmware's ``imu_mount`` parameter
carries a mounting's ``code``; ``protocol.codegen`` writes the same table into
the C header (``PROTO_IMU_MOUNT_TABLE``), and the simulator uses it to mount
its virtual chip wrong on purpose.

Frames
------
The robot frame is the firmware's hardware contract: ``+x`` forward (the
direction ``u > 0`` drives), ``+y`` to the robot's left, ``+z`` up along the
body, right-handed. The tilt ``phi`` is positive with the top leaning
backward, so a backward lean gives ``ax = +g sin(phi)``, ``az = g cos(phi)``
and a negative rate about ``+y`` (the firmware takes ``atan2(ax, az)`` and
``-gy``).

The chip frame is the one printed on the MPU6050 (its X, Y, Z arrows).

A mounting is named by which signed chip axis points robot-forward and which
points robot-up; the chip axis pointing left then follows (left = up x
forward). Six choices of the forward axis times four of the up axis
(perpendicular to it) give the 24 proper rotations of the cube.

Names
-----
``standard``
    Chip X forward, Z up (Y left): the mounting the firmware assumed before it
    had the parameter, code 0, the identity.
``x_backward``
    Chip X backward, Z up: the chip turned 180 deg about its Z axis.
``upside_down``
    Chip X forward, Z down: the chip turned 180 deg about its X axis.
``<a>_<forward|backward>_<b>_<up|down>``
    Every other mounting: chip axis ``a`` points forward or backward, chip
    axis ``b`` up or down, e.g. ``y_forward_z_up`` (the chip turned 90 deg
    about Z, its X pointing right), ``z_backward_x_up`` (standing on its
    edge, face backward).

A ``code`` is the position in ``MOUNTS``; codes are wire values and never
change meaning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

__all__ = [
    "CHIP_AXES",
    "MOUNTS",
    "MOUNTS_BY_CODE",
    "MOUNTS_BY_NAME",
    "STANDARD",
    "ImuMount",
    "ImuSample",
    "mount_named",
]

CHIP_AXES: Final = ("x", "y", "z")
"""The chip's axes in the order of its registers (and of TELEMETRY ax, ay, az / gx, gy, gz)."""

_SHORT_NAMES: Final[dict[tuple[int, int], str]] = {
    (+1, +3): "standard",
    (-1, +3): "x_backward",
    (+1, -3): "upside_down",
}
"""Readable names of the common mountings, keyed by (forward, up) signed chip axes."""

ImuSample = tuple[float, float, float, float, float, float]
"""``(ax, ay, az, gx, gy, gz)``: one accelerometer and gyro sample in some frame."""

# Signed chip axes: +1..+3 are +X..+Z, -1..-3 their opposites.
_FORWARD_ORDER: Final = (+1, -1, +2, -2, +3, -3)
_UP_ORDER: Final = (+3, -3, +1, -1, +2, -2)


@dataclass(frozen=True)
class ImuMount:
    """One axis-aligned mounting of the chip.

    Parameters
    ----------
    code : int
        The value of the firmware's ``imu_mount`` parameter (0..23).
    name : str
        Its name (see the module docstring).
    forward, left, up : int
        The signed chip axis along robot +x, +y, +z: ``+1``..``+3`` for chip
        +X..+Z, ``-1``..``-3`` for -X..-Z.

    """

    code: int
    name: str
    forward: int
    left: int
    up: int

    @property
    def axes(self) -> tuple[int, int, int]:
        """Signed chip axes along robot (x, y, z): robot_i = sign * chip[|axis| - 1]."""
        return (self.forward, self.left, self.up)

    def matrix(self) -> tuple[tuple[int, ...], ...]:
        """The rotation R with ``v_robot = R @ v_chip`` (rows: robot x, y, z).

        Returns
        -------
        tuple of 3 tuples of 3 int
            Entries in {-1, 0, 1}; a proper rotation (det +1).

        """
        return tuple(
            tuple((1 if axis > 0 else -1) if abs(axis) - 1 == col else 0 for col in range(3))
            for axis in self.axes
        )

    def to_robot(self, sample: ImuSample) -> ImuSample:
        """Map one chip-frame sample to the robot frame.

        Parameters
        ----------
        sample : ImuSample
            ``(ax, ay, az, gx, gy, gz)``: accelerometer along and gyro about the
            chip's X, Y, Z (any units). A proper rotation maps rates like vectors.

        Returns
        -------
        ImuSample
            The same along and about the robot's x, y, z.

        """
        a = [sample[abs(i) - 1] * (1 if i > 0 else -1) for i in self.axes]
        g = [sample[abs(i) + 2] * (1 if i > 0 else -1) for i in self.axes]
        return (a[0], a[1], a[2], g[0], g[1], g[2])

    def to_chip(self, sample: ImuSample) -> ImuSample:
        """Map a robot-frame sample to what this chip reads (the inverse of ``to_robot``).

        Parameters
        ----------
        sample : ImuSample
            ``(ax, ay, az, gx, gy, gz)`` along and about the robot's x, y, z.

        Returns
        -------
        ImuSample
            The same along and about the chip's X, Y, Z.

        """
        out = [0.0] * 6
        for robot_i, axis in enumerate(self.axes):
            sign = 1 if axis > 0 else -1
            out[abs(axis) - 1] = sample[robot_i] * sign
            out[abs(axis) + 2] = sample[robot_i + 3] * sign
        return (out[0], out[1], out[2], out[3], out[4], out[5])


def _cross(up: int, forward: int) -> int:
    # left = up x forward, on signed unit axes: e_i x e_j = +-e_k with the sign of (i, j, k)'s
    # permutation; the operands' signs multiply in.
    i, j = abs(up) - 1, abs(forward) - 1
    k = 3 - i - j
    cyclic = (j - i) % 3 == 1
    sign = (1 if cyclic else -1) * (1 if up > 0 else -1) * (1 if forward > 0 else -1)
    return sign * (k + 1)


def _name(forward: int, up: int) -> str:
    short = _SHORT_NAMES.get((forward, up))
    if short is not None:
        return short
    along = "forward" if forward > 0 else "backward"
    vertical = "up" if up > 0 else "down"
    return f"{CHIP_AXES[abs(forward) - 1]}_{along}_{CHIP_AXES[abs(up) - 1]}_{vertical}"


def _build() -> tuple[ImuMount, ...]:
    mounts: list[ImuMount] = []
    for forward in _FORWARD_ORDER:
        for up in _UP_ORDER:
            if abs(up) == abs(forward):
                continue
            code = len(mounts)
            mounts.append(ImuMount(code, _name(forward, up), forward, _cross(up, forward), up))
    return tuple(mounts)


MOUNTS: Final[tuple[ImuMount, ...]] = _build()
"""All 24 mountings, ``MOUNTS[code]``."""

MOUNTS_BY_CODE: Final[dict[int, ImuMount]] = {m.code: m for m in MOUNTS}
"""``MOUNTS`` keyed by code."""

MOUNTS_BY_NAME: Final[dict[str, ImuMount]] = {m.name: m for m in MOUNTS}
"""``MOUNTS`` keyed by name."""

STANDARD: Final = MOUNTS_BY_NAME["standard"]
"""Chip X forward, Y left, Z up: the identity, code 0 (the firmware's default)."""


def mount_named(name: str) -> ImuMount:
    """The mounting called ``name``.

    Parameters
    ----------
    name : str
        One of the names in ``MOUNTS_BY_NAME``.

    Returns
    -------
    ImuMount
        That mounting.

    Raises
    ------
    ValueError
        With one line listing the valid names, when ``name`` is none of them.

    """
    try:
        return MOUNTS_BY_NAME[name]
    except KeyError:
        valid = ", ".join(m.name for m in MOUNTS)
        raise ValueError(f"unknown IMU mounting {name!r} (one of: {valid})") from None


def _check() -> None:
    if len(MOUNTS) != 24 or len(MOUNTS_BY_NAME) != 24 or STANDARD.code != 0:
        raise AssertionError("the mounting table must hold 24 named rotations, standard first")


_check()
