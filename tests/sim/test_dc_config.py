"""SimConfig of the DC-motor robot: its defaults are the robot file's, from_robot reads any file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from groundstation.robot import load_robot
from groundstation.sim import SimConfig

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def test_the_defaults_are_paper_toml() -> None:
    assert SimConfig.from_robot(load_robot()) == SimConfig()


@pytest.mark.parametrize("name", ["heavy_tall.toml", "lipo_2s.toml"])
def test_from_robot_takes_every_physical_value_from_the_file(name: str) -> None:
    robot = load_robot(ROBOTS / name)
    cfg = SimConfig.from_robot(robot, motor_model="dc", seed=7)
    assert (cfg.motor_model, cfg.seed) == ("dc", 7)
    assert cfg.mass_body_kg == robot.body.mass_kg
    assert cfg.com_height_m == robot.body.com_height_m
    assert cfg.body_inertia_kg_m2 == robot.body.inertia_kg_m2
    assert cfg.l_imu_m == robot.body.imu_height_m
    assert cfg.mass_base_kg == robot.base.mass_kg
    assert cfg.wheel_radius_m == robot.base.wheel_radius_m
    assert cfg.friction_nspm == robot.base.friction_n_s_per_m
    assert cfg.wheel_inertia_kg_m2 == robot.base.wheel_inertia_kg_m2
    assert cfg.gear_ratio == robot.motor.gear_ratio
    assert cfg.rotor_inertia_kg_m2 == robot.motor.rotor_inertia_kg_m2
    assert cfg.motor_r_ohm == robot.motor.resistance_ohm
    assert cfg.motor_kt_nm_per_a == robot.motor.torque_constant_n_m_per_a
    assert cfg.gear_eff == robot.motor.gear_efficiency
    assert cfg.motor_coulomb_nm == robot.motor.coulomb_friction_n_m
    assert cfg.motor_viscous_nms == robot.motor.viscous_friction_n_m_s_per_rad
    assert (cfg.drop_v, cfg.drop_v_per_a) == (robot.driver.drop_v, robot.driver.drop_v_per_a)
    assert cfg.batt_v == robot.battery.voltage_v
    assert cfg.batt_r_ohm == robot.battery.internal_resistance_ohm
    assert cfg.batt_divider == robot.battery.divider_ratio
    assert cfg.enc_cpr == robot.encoder.counts_per_rev
    assert cfg.accel_density_ug == robot.imu.accel_noise_ug_per_rt_hz
    assert cfg.gyro_density_mdps == robot.imu.gyro_noise_mdps_per_rt_hz
    assert cfg.u_max_n == robot.control.u_max_n
    # every field reaches robot-sim's command line
    args = cfg.args()
    assert f"--mass-body={robot.body.mass_kg!r}" in args
    assert f"--batt-v={robot.battery.voltage_v!r}" in args
    assert "--motor-model=dc" in args


def test_from_robot_refuses_an_unknown_override() -> None:
    with pytest.raises(TypeError, match="SimConfig has no field gear"):
        SimConfig.from_robot(load_robot(), gear=3.0)


def test_args_name_each_field_once() -> None:
    names = [a.split("=", 1)[0] for a in SimConfig().args()]
    assert len(names) == len(set(names))
    cfg = dataclasses.replace(SimConfig(), motor_model="dc")
    assert "--motor-model=dc" in cfg.args()
