"""Bring-up writes its findings into the robot file's [wiring] and leaves the rest as it was."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from groundstation.bringup.robot_file import with_wiring, write_wiring
from groundstation.errors import RobotFileError
from groundstation.robot import DEFAULT_ROBOT_FILE, load_robot

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"

FOUND = {
    "imu_mount": "x_backward",
    "motor_left_reversed": True,
    "encoder_right_reversed": True,
    "confirmed": True,
}


def test_the_wiring_is_replaced_in_place_and_nothing_else_changes(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    original = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")
    path.write_text(original, encoding="utf-8")
    robot = write_wiring(path, FOUND)
    assert robot.wiring.imu_mount == "x_backward"
    assert robot.wiring.motor_left_reversed
    assert not robot.wiring.motor_right_reversed
    assert robot.wiring.encoder_right_reversed
    assert robot.wiring.confirmed
    new = path.read_text(encoding="utf-8")
    changed = [
        (a, b) for a, b in zip(original.splitlines(), new.splitlines(), strict=True) if a != b
    ]
    assert [b for _, b in changed] == [
        'imu_mount = "x_backward"',
        "motor_left_reversed = true",
        "encoder_right_reversed = true",
    ]
    # the file's comment beside confirmed stays
    assert re.search(r"^confirmed = true +# the paper's robot", new, re.MULTILINE)
    assert load_robot(path) == robot


def test_a_file_without_the_table_gets_one(tmp_path: Path) -> None:
    full = (TEST_ROBOTS / "lipo_2s.toml").read_text(encoding="utf-8")
    text = full[: full.index("[wiring]")]  # a robot never brought up
    path = tmp_path / "lipo.toml"
    path.write_text(text, encoding="utf-8")
    robot = write_wiring(path, FOUND)
    assert robot.wiring.imu_mount == "x_backward"
    assert path.read_text(encoding="utf-8").startswith(text)


def test_missing_keys_are_added_to_the_table_before_the_next_one() -> None:
    text = '[a]\nx = 1\n\n[wiring]\nimu_mount = "standard"\n\n# about b\n[b]\ny = 2\n'
    new = with_wiring(text, {"imu_mount": "upside_down", "confirmed": True})
    assert new == (
        '[a]\nx = 1\n\n[wiring]\nimu_mount = "upside_down"\nconfirmed = true\n\n# about b\n'
        "[b]\ny = 2\n"
    )


def test_a_bad_value_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    original = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")
    path.write_text(original, encoding="utf-8")
    with pytest.raises(RobotFileError, match="imu_mount"):
        write_wiring(path, {"imu_mount": "sideways"})
    assert path.read_text(encoding="utf-8") == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml"]
    with pytest.raises(ValueError, match="not a \\[wiring\\] key: colour"):
        with_wiring(original, {"colour": "red"})
