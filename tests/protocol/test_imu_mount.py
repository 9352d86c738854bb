"""The IMU mounting table: 24 proper rotations, their names, and the C header's copy."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from protocol import codegen
from protocol.imu_mount import MOUNTS, MOUNTS_BY_NAME, STANDARD, ImuMount, mount_named

HEADER = codegen.C_DIR / "proto_gen.h"


def _matrix(m: ImuMount) -> np.ndarray:
    return np.array(m.matrix(), dtype=float)


def _rot_x(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_the_table_holds_the_24_distinct_proper_rotations() -> None:
    assert [m.code for m in MOUNTS] == list(range(24))
    matrices = {m.matrix() for m in MOUNTS}
    assert len(matrices) == 24
    for m in MOUNTS:
        r = _matrix(m)
        assert np.array_equal(r @ r.T, np.eye(3)), m.name
        assert round(float(np.linalg.det(r))) == 1, m.name


def test_names_are_unique_and_looked_up() -> None:
    assert len({m.name for m in MOUNTS}) == 24
    assert all(re.fullmatch(r"[a-z_]+", m.name) for m in MOUNTS)
    assert mount_named("x_backward") is MOUNTS_BY_NAME["x_backward"]
    with pytest.raises(ValueError, match=r"^unknown IMU mounting 'sideways' \(one of: standard, "):
        mount_named("sideways")


def test_standard_is_the_identity_and_code_0() -> None:
    assert STANDARD.code == 0
    assert STANDARD.name == "standard"
    assert np.array_equal(_matrix(STANDARD), np.eye(3))
    assert STANDARD.to_robot((1, 2, 3, 4, 5, 6)) == (1, 2, 3, 4, 5, 6)


def test_the_named_mountings_are_the_turns_they_say() -> None:
    # The chip turned by T relative to standard reads v_chip = T^T v_robot, so R = T.
    assert np.allclose(_matrix(mount_named("x_backward")), _rot_z(180))
    assert np.allclose(_matrix(mount_named("upside_down")), _rot_x(180))
    assert np.allclose(_matrix(mount_named("y_forward_z_up")), _rot_z(-90))
    # Systematic names say which chip axis points forward and which up.
    for m in MOUNTS:
        if m.name in {"standard", "x_backward", "upside_down"}:
            continue
        a = _matrix(m)
        chip_forward = a[0]  # robot x in chip coordinates
        chip_up = a[2]
        for name_axis, direction, vec in (
            (m.name.split("_")[0], m.name.split("_")[1], chip_forward),
            (m.name.split("_")[2], m.name.split("_")[3], chip_up),
        ):
            index = "xyz".index(name_axis)
            sign = 1 if direction in {"forward", "up"} else -1
            assert vec[index] == sign, m.name


def test_to_chip_inverts_to_robot_and_both_are_the_matrix() -> None:
    sample = (0.1, -2.0, 9.81, 3.0, -0.5, 0.25)
    for m in MOUNTS:
        r = _matrix(m)
        chip = m.to_chip(sample)
        assert np.allclose(chip[:3], r.T @ np.array(sample[:3]))
        assert np.allclose(chip[3:], r.T @ np.array(sample[3:]))
        assert m.to_robot(chip) == pytest.approx(sample)


def test_every_mounting_recovers_the_tilt_the_firmware_way() -> None:
    # A backward lean phi at rate w: gravity's reaction along robot (sin phi, 0, cos phi), a rate
    # -w about robot y; atan2(ax, az) and -gy of the robot-frame sample give phi and w back.
    phi, rate = math.radians(12.0), 0.7
    robot = (math.sin(phi), 0.0, math.cos(phi), 0.0, -rate, 0.0)
    for m in MOUNTS:
        ax, _, az, _, gy, _ = m.to_robot(m.to_chip(robot))
        assert math.atan2(ax, az) == pytest.approx(phi), m.name
        assert -gy == pytest.approx(rate), m.name


def test_the_c_header_carries_the_same_table() -> None:
    rows = re.findall(
        r"^    X\((\d+), ([A-Z_]+), (-?\d), (-?\d), (-?\d)\) \\$",
        HEADER.read_text(encoding="utf-8"),
        flags=re.MULTILINE,
    )
    assert [(int(c), n, int(f), int(left), int(u)) for c, n, f, left, u in rows] == [
        (m.code, m.name.upper(), m.forward, m.left, m.up) for m in MOUNTS
    ]
    assert "#define PROTO_IMU_MOUNT_COUNT 24u" in HEADER.read_text(encoding="utf-8")
