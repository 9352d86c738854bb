"""The robot file: the shipped files load, values round-trip, every bad file is one line."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

from groundstation.errors import GroundstationError
from groundstation.robot import (
    DEFAULT_ROBOT_FILE,
    Miswire,
    Robot,
    RobotFileError,
    Wiring,
    hold_check,
    load_robot,
    parse_robot,
    robot_as_dict,
)

TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"
PAPER_TEXT = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")


def variant(tmp_path: Path, old: str, new: str, name: str = "variant.toml") -> Path:
    """paper.toml with one exact piece of text replaced, written to a file."""
    assert PAPER_TEXT.count(old) == 1, old
    path = tmp_path / name
    path.write_text(PAPER_TEXT.replace(old, new), encoding="utf-8")
    return path


def one_line_error(path: Path) -> str:
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"robot file {path}: ")
    return message.removeprefix(f"robot file {path}: ")


def test_the_default_is_the_shipped_paper_robot() -> None:
    robot = load_robot()
    assert robot.path == DEFAULT_ROBOT_FILE
    assert robot.path.is_absolute()
    assert DEFAULT_ROBOT_FILE.parts[-3:] == ("groundstation", "robots", "paper.toml")
    assert robot.name == "paper"
    assert robot.toml_text == PAPER_TEXT
    # The paper's Table 1 and the drive of the contract.
    assert robot.body.mass_kg == 0.285
    assert robot.body.com_height_m == 0.0565
    assert robot.body.inertia_kg_m2 == pytest.approx(0.285 * 0.113**2, rel=1e-9)
    assert robot.base.mass_kg == 0.285
    assert robot.base.wheel_radius_m == 0.0325
    assert robot.motor.gear_ratio == 34.0
    assert robot.motor.rotor_inertia_kg_m2 == 5.0e-7
    assert robot.base.wheel_inertia_kg_m2 == 3.2e-5
    assert robot.motor.torque_constant_n_m_per_a == 0.0107
    assert robot.driver.drop_v == 1.8
    assert robot.battery.divider_ratio == 4.0
    assert robot.encoder.counts_per_rev == 1496
    assert robot.imu.accel_noise_ug_per_rt_hz == 400.0
    assert (robot.control.q11, robot.control.q22, robot.control.r) == (1650.0, 25.0, 3.0)
    assert robot.control.tilt_cutoff_deg == 45.0
    assert robot.tilt_cutoff_rad == pytest.approx(math.pi / 4)


def test_load_robot_takes_a_str_or_a_path() -> None:
    assert load_robot(str(DEFAULT_ROBOT_FILE)) == load_robot(DEFAULT_ROBOT_FILE)


@pytest.mark.parametrize(
    "path",
    [DEFAULT_ROBOT_FILE, TEST_ROBOTS / "heavy_tall.toml", TEST_ROBOTS / "lipo_2s.toml"],
    ids=lambda p: p.stem,
)
def test_values_round_trip(path: Path) -> None:
    robot = load_robot(path)
    expected = tomllib.loads(path.read_text(encoding="utf-8"))
    # The optional tables' keys come back with their defaults where the file leaves them out.
    defaults = {"miswire": dataclasses.asdict(Miswire())}
    expected["sim"] = {**defaults, **expected.get("sim", {})}
    expected["wiring"] = {**dataclasses.asdict(Wiring()), **expected.get("wiring", {})}
    assert robot_as_dict(robot) == expected
    # Integer keys stay integers, every float key is a float even when written as an integer.
    assert type(robot.encoder.counts_per_rev) is int
    assert type(robot.control.loop_hz) is int
    assert type(robot.driver.pwm_hz) is int
    assert all(type(v) is float for v in dataclasses.asdict(robot.body).values())


def test_the_test_robots_are_what_their_names_say() -> None:
    heavy = load_robot(TEST_ROBOTS / "heavy_tall.toml")
    lipo = load_robot(TEST_ROBOTS / "lipo_2s.toml")
    paper = load_robot()
    assert heavy.body.mass_kg == 0.6
    assert heavy.body.com_height_m == 0.12
    assert heavy.body.inertia_kg_m2 == pytest.approx(0.6 * (0.24**2 + 0.06**2) / 12, rel=1e-3)
    assert heavy.base == paper.base
    assert heavy.motor == paper.motor
    assert lipo.battery.voltage_v == 7.4
    assert lipo.body == paper.body
    assert lipo.motor == paper.motor


def test_a_robot_is_frozen() -> None:
    robot = load_robot()
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.body.mass_kg = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.name = "other"  # type: ignore[misc]


def test_the_error_is_a_groundstation_error_and_a_value_error() -> None:
    assert issubclass(RobotFileError, GroundstationError)
    assert issubclass(RobotFileError, ValueError)


def test_parse_robot_names_the_given_path() -> None:
    robot = parse_robot(PAPER_TEXT, path=Path("/somewhere/mine.toml"))
    assert robot.path == Path("/somewhere/mine.toml")
    with pytest.raises(RobotFileError, match=r"^robot file /somewhere/x.toml: missing key name$"):
        parse_robot(PAPER_TEXT.replace('name = "paper"', ""), path=Path("/somewhere/x.toml"))


def test_an_unreadable_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    assert one_line_error(missing) == "cannot read it (No such file or directory)"
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"name = '\xff\xfe'\n")
    assert one_line_error(binary).startswith("not UTF-8 text")


def test_a_toml_syntax_error_names_its_line(tmp_path: Path) -> None:
    path = variant(tmp_path, "mass_kg = 0.285                 # Table 1: m", "mass_kg 0.285")
    line = PAPER_TEXT.splitlines().index("mass_kg = 0.285                 # Table 1: m") + 1
    message = one_line_error(path)
    assert message.startswith("not valid TOML: ")
    assert f"line {line}," in message


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('name = "paper"', "", "missing key name"),
        (
            "[driver]",
            "[drivers]",
            "unknown table [drivers] (tables: body, base, motor, driver, "
            "battery, encoder, imu, control, sim, wiring)",
        ),
        ("gear_ratio = 34.0 ", "# ", "missing key motor.gear_ratio"),
        (
            "counts_per_rev = 1496 ",
            "count_per_rev = 1496 ",
            "unknown key encoder.count_per_rev (did you mean encoder.counts_per_rev?)",
        ),
        (
            "pwm_hz = 7812 ",
            "pwm_hz = 7812\ncolour = 'red' ",
            "unknown key driver.colour ([driver] has: drop_v, drop_v_per_a, pwm_hz)",
        ),
        (
            'name = "paper"',
            'name = "paper"\nmass_kg = 1.0',
            "unknown key mass_kg (the file has: name, body, base, motor, driver, battery, "
            "encoder, imu, control, sim, wiring)",
        ),
    ],
    ids=["no-name", "unknown-table", "missing-key", "misspelt-key", "unknown-key", "top-level-key"],
)
def test_missing_and_unknown(tmp_path: Path, old: str, new: str, expected: str) -> None:
    assert one_line_error(variant(tmp_path, old, new)) == expected


def test_a_missing_table(tmp_path: Path) -> None:
    start = PAPER_TEXT.index("[encoder]")
    end = PAPER_TEXT.index("[imu]")
    path = variant(tmp_path, PAPER_TEXT[start:end], "")
    assert one_line_error(path) == "missing table [encoder]"


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            "mass_kg = 0.285                 # Table 1: m",
            'mass_kg = "heavy"',
            'body.mass_kg = "heavy" must be a number, not a string',
        ),
        (
            "mass_kg = 0.285                 # Table 1: m",
            "mass_kg = true",
            "body.mass_kg = true must be a number, not a boolean",
        ),
        (
            "counts_per_rev = 1496 ",
            "counts_per_rev = 1496.0 ",
            "encoder.counts_per_rev = 1496 must be an integer, not a float",
        ),
        (
            "loop_hz = 500 ",
            "loop_hz = false ",
            "control.loop_hz = false must be an integer, not a boolean",
        ),
        ("r = 3.0 ", "r = [3.0] ", "control.r = [3.0] must be a number, not an array"),
        ('name = "paper"', "name = 7", "name = 7 must be a string, not an integer"),
        ('name = "paper"', 'name = "  "', 'name = "  " must be a non-empty single line'),
        ('name = "paper"', 'name = "paper"\nimu = 3', "imu must be a table [imu], not an integer"),
    ],
    ids=[
        "string",
        "bool",
        "float-for-int",
        "bool-for-int",
        "array",
        "name-int",
        "name-blank",
        "table-scalar",
    ],
)
def test_wrong_types(tmp_path: Path, old: str, new: str, expected: str) -> None:
    text = PAPER_TEXT.replace(old, new, 1)
    if old == 'name = "paper"' and "imu = 3" in new:
        # A TOML file cannot define imu twice: drop the real table.
        start, end = text.index("[imu]"), text.index("[control]")
        text = text[:start] + text[end:]
    path = tmp_path / "variant.toml"
    path.write_text(text, encoding="utf-8")
    assert one_line_error(path) == expected


def test_an_integer_is_a_float(tmp_path: Path) -> None:
    path = variant(tmp_path, "gear_ratio = 34.0 ", "gear_ratio = 34 ")
    robot = load_robot(path)
    assert robot.motor.gear_ratio == 34.0
    assert type(robot.motor.gear_ratio) is float


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "+inf"])
def test_not_finite(tmp_path: Path, value: str) -> None:
    path = variant(tmp_path, "drop_v = 1.8 ", f"drop_v = {value} ")
    shown = {"nan": "nan", "inf": "inf", "-inf": "-inf", "+inf": "inf"}[value]
    assert one_line_error(path) == f"driver.drop_v = {shown} is not finite"


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            "mass_kg = 0.285                 # Table 1: m",
            "mass_kg = -0.285",
            "body.mass_kg = -0.285 must be > 0",
        ),
        (
            "mass_kg = 0.285                 # Table 1: M",
            "mass_kg = 0",
            "base.mass_kg = 0 must be > 0",
        ),
        ("wheel_radius_m = 0.0325 ", "wheel_radius_m = 0 ", "base.wheel_radius_m = 0 must be > 0"),
        (
            "gear_efficiency = 0.75 ",
            "gear_efficiency = 1.2 ",
            "motor.gear_efficiency = 1.2 must be in (0, 1]",
        ),
        (
            "gear_efficiency = 0.75 ",
            "gear_efficiency = 0 ",
            "motor.gear_efficiency = 0 must be in (0, 1]",
        ),
        ("gear_ratio = 34.0 ", "gear_ratio = 0.5 ", "motor.gear_ratio = 0.5 must be >= 1"),
        (
            "friction_n_s_per_m = 0.1 ",
            "friction_n_s_per_m = -0.1 ",
            "base.friction_n_s_per_m = -0.1 must be >= 0",
        ),
        ("resistance_ohm = 4.0 ", "resistance_ohm = 0.0 ", "motor.resistance_ohm = 0 must be > 0"),
        ("counts_per_rev = 1496 ", "counts_per_rev = 0 ", "encoder.counts_per_rev = 0 must be > 0"),
        ("r = 3.0 ", "r = 0.0 ", "control.r = 0 must be > 0"),
        (
            "tilt_cutoff_deg = 45.0 ",
            "tilt_cutoff_deg = 90.0 ",
            "control.tilt_cutoff_deg = 90 must be in (0, 90)",
        ),
        (
            "com_height_m = 0.0565 ",
            "com_height_m = 0.2 ",
            "body.com_height_m = 0.2 is above body.height_m = 0.113: the centre of mass must lie "
            "in the body",
        ),
        (
            "imu_height_m = 0.08 ",
            "imu_height_m = 0.2 ",
            "body.imu_height_m = 0.2 is above body.height_m = 0.113: the IMU sits on the body",
        ),
        (
            "wheel_inertia_kg_m2 = 3.2e-5 ",
            "wheel_inertia_kg_m2 = 1e-3 ",
            "base.wheel_inertia_kg_m2 = 0.001 exceeds base.mass_kg x base.wheel_radius_m^2 = "
            "0.000301: more than all of the base's mass on the rim",
        ),
        (
            "voltage_v = 11.1 ",
            "voltage_v = 1.5 ",
            "battery.voltage_v = 1.5 is not above driver.drop_v = 1.8: the motors would get no "
            "voltage",
        ),
        (
            "divider_ratio = 4.0 ",
            "divider_ratio = 0.5 ",
            "battery.divider_ratio = 0.5 must be 0 (none wired) or >= 1 (a resistor divider only "
            "divides)",
        ),
        (
            "divider_ratio = 4.0 ",
            "divider_ratio = 2.0 ",
            "battery.divider_ratio = 2 puts 5.55 V of battery.voltage_v = 11.1 on ADC1, above its "
            "5 V reference",
        ),
    ],
    ids=[
        "negative-mass",
        "zero-base-mass",
        "zero-radius",
        "efficiency-above-1",
        "efficiency-zero",
        "gear-below-1",
        "negative-friction",
        "zero-resistance",
        "zero-cpr",
        "zero-r",
        "cutoff-90",
        "com-above-top",
        "imu-above-top",
        "wheel-inertia",
        "battery-low",
        "divider-below-1",
        "divider-too-low",
    ],
)
def test_not_physical(tmp_path: Path, old: str, new: str, expected: str) -> None:
    assert one_line_error(variant(tmp_path, old, new)) == expected


def test_no_divider_is_allowed(tmp_path: Path) -> None:
    robot = load_robot(variant(tmp_path, "divider_ratio = 4.0 ", "divider_ratio = 0 "))
    assert robot.battery.divider_ratio == 0.0


def test_the_paper_robot_holds_with_the_documented_numbers() -> None:
    robot = load_robot()
    check = hold_check(robot)
    # By hand: stall current i from 4 i = 11.1 - 0.3 i - (1.8 + 1.4 (i - 1)) (above 1 A).
    i_stall = (11.1 - 1.8 + 1.4) / (4.0 + 0.3 + 1.4)
    assert check.stall_current_a == pytest.approx(i_stall, rel=1e-12)
    stall = 2 * 34 * 0.75 * (0.0107 * i_stall - 0.0018) / 0.0325
    assert check.stall_force_n == pytest.approx(stall, rel=1e-12)
    assert check.stall_force_n == pytest.approx(28.69, abs=0.01)
    # At 45 deg, a = 1.694 and c = m l cos(45) - 2 G (G - 1) J_r / r.
    a = 0.57 + (3.2e-5 + 2 * 34**2 * 5e-7) / 0.0325**2
    c = 0.285 * 0.0565 * math.cos(math.pi / 4) - 2 * 34 * 33 * 5e-7 / 0.0325
    static = 0.285 * 9.8 * 0.0565 * math.sin(math.pi / 4)
    assert check.static_torque_n_m == pytest.approx(static, rel=1e-12)
    assert check.catch_force_n == pytest.approx(static / (0.0325 + c / a), rel=1e-12)
    assert check.catch_force_n == pytest.approx(5.92, abs=0.01)
    assert check.holds
    assert check.margin == pytest.approx(4.85, abs=0.01)


def test_below_one_amp_the_drop_is_fixed(tmp_path: Path) -> None:
    robot = load_robot(variant(tmp_path, "resistance_ohm = 4.0 ", "resistance_ohm = 10.0 "))
    assert hold_check(robot).stall_current_a == pytest.approx((11.1 - 1.8) / 10.3, rel=1e-12)


def test_motors_that_cannot_hold_the_robot(tmp_path: Path) -> None:
    # A 2:1 gearbox: the same motor gives 1/17 of the torque at the wheel.
    path = variant(tmp_path, "gear_ratio = 34.0 ", "gear_ratio = 2.0 ")
    assert one_line_error(path) == (
        "control.tilt_cutoff_deg = 45: the motors cannot hold this robot: catching a 45 deg "
        "lean needs |u| = 2.18 N, but both motors stall at 1.69 N (1.88 A each at "
        "battery.voltage_v = 11.1 V)"
    )
    # The same robot with a tighter cut-off is fine: the lean to catch is smaller.
    text = path.read_text(encoding="utf-8").replace(
        "tilt_cutoff_deg = 45.0", "tilt_cutoff_deg = 25.0"
    )
    robot = parse_robot(text, path=path)
    assert hold_check(robot).holds


def test_a_low_battery_cannot_hold_the_heavy_robot(tmp_path: Path) -> None:
    text = (TEST_ROBOTS / "heavy_tall.toml").read_text(encoding="utf-8")
    path = tmp_path / "heavy_on_one_cell.toml"
    path.write_text(text.replace("voltage_v = 11.1 ", "voltage_v = 3.7 "), encoding="utf-8")
    message = one_line_error(path)
    assert message.startswith("control.tilt_cutoff_deg = 45: the motors cannot hold this robot")
    assert "needs |u| = 12.3 N" in message
    assert "battery.voltage_v = 3.7 V" in message


def test_heavy_rotors_only_shorten_the_lever(tmp_path: Path) -> None:
    # r + c/a = (r (M + m) + m l cos(phi) + (J_w + 2 G J_r) / r) / a > 0 for any rotor:
    # huge rotors make the lean 19x harder to catch, they never make it impossible.
    text = PAPER_TEXT.replace("rotor_inertia_kg_m2 = 5.0e-7 ", "rotor_inertia_kg_m2 = 5.0e-4 ")
    robot = parse_robot(
        text.replace("tilt_cutoff_deg = 45.0", "tilt_cutoff_deg = 5.0"), path=tmp_path
    )
    assert hold_check(robot).catch_force_n == pytest.approx(
        hold_check(load_robot()).catch_force_n
        * 19.1
        * math.sin(math.radians(5))
        / math.sin(math.pi / 4),
        rel=0.05,
    )
    path = tmp_path / "flywheels.toml"
    path.write_text(text, encoding="utf-8")
    assert "needs |u| = 113 N, but both motors stall at 28.7 N" in one_line_error(path)


def test_the_sim_table_is_allowed_empty_and_refuses_keys(tmp_path: Path) -> None:
    robot = load_robot(variant(tmp_path, "[encoder]", "[sim]\n\n[encoder]"))
    assert robot.sim == load_robot().sim
    path = variant(tmp_path, "[encoder]", "[sim]\nspeed = 2\n\n[encoder]", "sim_key.toml")
    assert (
        one_line_error(path) == "unknown key sim.speed ([sim] holds only the table [sim.miswire])"
    )
    path = variant(tmp_path, "[encoder]", "[sim.other]\nleft = true\n\n[encoder]", "sub.toml")
    assert one_line_error(path) == "unknown table [sim.other]"


def test_robot_is_a_value() -> None:
    assert load_robot() == load_robot()
    assert isinstance(load_robot(), Robot)
