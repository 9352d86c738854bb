"""The parameter set a robot file implies, and a robot's report against its file."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from groundstation.design.robot_design import design_for_robot
from groundstation.robot import load_robot
from groundstation.robot.firmware_params import (
    DRIVE_MODE_DC,
    DRIVE_MODE_FORCE,
    params_for_robot,
    robot_differences,
    robot_fields,
)
from protocol.messages import Params, check_params
from protocol.spec import ParamStatus

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def test_the_firmware_defaults_are_the_paper_robot_file() -> None:
    # A robot with a blank EEPROM runs the default robot file's drive and geometry.
    assert robot_differences(Params.defaults(), load_robot()) == ()


def test_a_robot_file_sets_its_drive_geometry_and_designed_gains() -> None:
    robot = load_robot(TEST_ROBOTS / "lipo_2s.toml")
    design = design_for_robot(robot)
    params = params_for_robot(robot, design)
    assert check_params(params)[0] == ParamStatus.OK
    assert params.drive_mode == DRIVE_MODE_DC
    assert params.batt_v == pytest.approx(robot.battery.voltage_v, rel=1e-6)
    assert params.gear_ratio == pytest.approx(robot.motor.gear_ratio)
    assert params.enc_cpr == robot.encoder.counts_per_rev
    assert (params.k_phi, params.k_phidot) == pytest.approx(design.K, rel=1e-6)
    assert (params.q_phi, params.q_phidot, params.r) == pytest.approx(
        (robot.control.q11, robot.control.q22, robot.control.r)
    )
    assert (params.k_x, params.k_xdot) == (0.0, 0.0)
    assert robot_differences(params, robot) == ()
    # Fields the file does not decide keep the base set's values.
    assert params.kf_r == Params.defaults().kf_r


def test_a_force_source_drive_and_a_position_hold_design() -> None:
    robot = load_robot()
    design = design_for_robot(robot, states=4)
    params = params_for_robot(robot, design, drive="ideal_force")
    assert params.drive_mode == DRIVE_MODE_FORCE
    assert params.k_x == pytest.approx(design.gains["k_x"], rel=1e-6)
    assert params.k_x != 0.0
    assert params.q_x == pytest.approx(design.q[0])


def test_what_differs_is_named_with_both_values() -> None:
    robot = load_robot(TEST_ROBOTS / "heavy_tall.toml")
    reported = msgspec.structs.replace(Params.defaults(), gear_ratio=30.0)
    lines = [d.line() for d in robot_differences(reported, robot)]
    file_fields = robot_fields(robot)
    paper = robot_fields(load_robot())
    expected = {name for name in file_fields if file_fields[name] != paper[name]} | {"gear_ratio"}
    assert {line.split(":")[0] for line in lines} == expected
    gear = next(line for line in lines if line.startswith("gear_ratio"))
    assert gear == f"gear_ratio: robot 30, file {robot.motor.gear_ratio:g}"
