"""The robot file's ``[wiring]`` and ``[sim.miswire]``: optional keys, defaults wired right."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.robot import (
    DEFAULT_ROBOT_FILE,
    MOUNT_NAMES,
    Miswire,
    RobotFileError,
    Wiring,
    load_robot,
    parse_robot,
)
from protocol.imu_mount import MOUNTS

PAPER_TEXT = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")
TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"
NO_WIRING = PAPER_TEXT[: PAPER_TEXT.index("\n[wiring]")] + "\n"


def _error(text: str) -> str:
    path = Path("/robots/x.toml")
    with pytest.raises(RobotFileError) as info:
        parse_robot(text, path=path)
    message = str(info.value)
    assert "\n" not in message
    return message.removeprefix(f"robot file {path}: ")


def test_the_paper_robot_is_wired_right_and_confirmed() -> None:
    robot = load_robot()
    assert robot.wiring == Wiring(confirmed=True)
    assert robot.wiring.imu_mount == "standard"
    assert robot.sim.miswire == Miswire()


def test_without_the_tables_the_wiring_is_the_contracts_and_not_confirmed() -> None:
    robot = parse_robot(NO_WIRING, path=Path("/robots/new.toml"))
    assert robot.wiring == Wiring()
    assert not robot.wiring.confirmed
    assert not robot.wiring.motor_left_reversed
    assert robot.sim.miswire.imu_mount == "standard"


def test_the_mounting_names_are_the_protocol_tables() -> None:
    assert tuple(m.name for m in MOUNTS) == MOUNT_NAMES
    assert {"standard", "x_backward", "upside_down"} <= set(MOUNT_NAMES)


def test_every_key_is_read() -> None:
    text = NO_WIRING + (
        "\n[wiring]\n"
        'imu_mount = "upside_down"\n'
        "motor_left_reversed = true\nmotor_right_reversed = true\n"
        "encoder_left_reversed = true\nencoder_right_reversed = true\n"
        "confirmed = true\n"
        "\n[sim.miswire]\n"
        'imu_mount = "y_forward_z_up"\n'
        "motor_left_reversed = true\nmotor_right_reversed = true\n"
        "encoder_left_reversed = true\nencoder_right_reversed = true\n"
    )
    robot = parse_robot(text, path=Path("/robots/all.toml"))
    assert robot.wiring == Wiring("upside_down", True, True, True, True, True)
    assert robot.sim.miswire == Miswire(True, True, True, True, "y_forward_z_up")


def test_the_miswired_test_robot() -> None:
    robot = load_robot(TEST_ROBOTS / "miswired.toml")
    assert robot.sim.miswire == Miswire(motor_left_reversed=True, imu_mount="x_backward")
    assert robot.wiring == Wiring()  # never brought up
    paper = load_robot()
    assert (robot.body, robot.base, robot.motor, robot.control) == (
        paper.body,
        paper.base,
        paper.motor,
        paper.control,
    )


@pytest.mark.parametrize(
    ("table", "line", "expected"),
    [
        (
            "wiring",
            'imu_mount = "x_backwards"',
            'wiring.imu_mount = "x_backwards" is not an IMU mounting (did you mean x_backward?)',
        ),
        (
            "sim.miswire",
            "imu_mount = 3",
            "sim.miswire.imu_mount = 3 must be a string, not an integer",
        ),
        (
            "sim.miswire",
            "motor_left_reversed = 1",
            "sim.miswire.motor_left_reversed = 1 must be a boolean (true or false), "
            "not an integer",
        ),
        (
            "wiring",
            'confirmed = "yes"',
            'wiring.confirmed = "yes" must be a boolean (true or false), not a string',
        ),
        (
            "sim.miswire",
            "motor_left_reverse = true",
            "unknown key sim.miswire.motor_left_reverse "
            "(did you mean sim.miswire.motor_left_reversed?)",
        ),
        (
            "sim.miswire",
            "confirmed = true",
            "unknown key sim.miswire.confirmed ([sim.miswire] has: motor_left_reversed, "
            "motor_right_reversed, encoder_left_reversed, encoder_right_reversed, imu_mount)",
        ),
        (
            "wiring",
            'imu_mount = "sideways"',
            'wiring.imu_mount = "sideways" is not an IMU mounting (one of: '
            + ", ".join(MOUNT_NAMES)
            + ")",
        ),
    ],
    ids=["misspelt-mount", "mount-type", "flag-int", "flag-str", "misspelt-key", "no-such-key",
         "unknown-mount"],
)  # fmt: skip
def test_a_bad_value_is_one_line_naming_the_key(table: str, line: str, expected: str) -> None:
    assert _error(NO_WIRING + f"\n[{table}]\n{line}\n") == expected


def test_sim_miswire_must_be_a_table() -> None:
    text = NO_WIRING + "\n[sim]\nmiswire = true\n"
    assert _error(text) == "sim.miswire must be a table [sim.miswire], not a boolean"


def test_the_commented_example_in_paper_toml_is_a_valid_miswire_table() -> None:
    example = PAPER_TEXT[PAPER_TEXT.index("# [sim.miswire]") :]
    uncommented = "\n".join(
        line.removeprefix("# ")
        for line in example.splitlines()
        if line.startswith(("# [sim.miswire]", "# motor_", "# imu_mount"))
    )
    robot = parse_robot(PAPER_TEXT + "\n" + uncommented + "\n", path=Path("/robots/example.toml"))
    assert robot.sim.miswire == Miswire(motor_left_reversed=True, imu_mount="x_backward")
