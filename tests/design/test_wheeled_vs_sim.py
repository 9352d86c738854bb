"""The design's wheeled model against the simulator's own plant (``firmware/sim/src/wip.c``).

Two implementations of the same robot written apart: the C plant the simulated
robot runs, linearised here by finite differences, must give the matrices the
station designs its gains on, for every robot file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.design.model import wheeled_model
from groundstation.robot import Robot, load_robot
from tests.sim import simphys as sp

pytestmark = pytest.mark.sim

TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"
ROBOT_FILES = [None, TEST_ROBOTS / "heavy_tall.toml", TEST_ROBOTS / "lipo_2s.toml"]


def wip_params(robot: Robot) -> sp.WipParams:
    p = sp.lib().wip_default_params()
    body, base = robot.body, robot.base
    p.body.M_kg, p.body.m_kg = base.mass_kg, body.mass_kg
    p.body.l_m, p.body.I_kgm2 = body.com_height_m, body.inertia_kg_m2
    p.body.b_nspm = base.friction_n_s_per_m
    p.r_m, p.j_w_kgm2 = base.wheel_radius_m, base.wheel_inertia_kg_m2
    p.j_r_kgm2 = robot.motor.rotor_inertia_kg_m2
    p.drive.gear_ratio = robot.motor.gear_ratio
    return p


def simulator_linearisation(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """``A``, ``B`` of ``[x, x_dot, phi, phi_dot]`` from the C plant's accelerations."""
    p = wip_params(robot)
    h = 1e-6

    def f(x: float, x_dot: float, phi: float, phi_dot: float, u: float) -> np.ndarray:
        s = sp.state(phi_rad=phi, phi_dot_rps=phi_dot, x_m=x, x_dot_mps=x_dot)
        xdd, pdd = sp.wip_accel(p, s, u * robot.base.wheel_radius_m)  # the C side takes torque
        return np.array([x_dot, xdd, phi_dot, pdd])

    a = np.zeros((4, 4))
    for j in range(4):
        plus = [0.0] * 5
        minus = [0.0] * 5
        plus[j], minus[j] = h, -h
        a[:, j] = (f(*plus) - f(*minus)) / (2 * h)
    b = ((f(0, 0, 0, 0, h) - f(0, 0, 0, 0, -h)) / (2 * h)).reshape(4, 1)
    return a, b


@pytest.mark.parametrize("robot_file", ROBOT_FILES, ids=lambda p: "paper" if p is None else p.stem)
def test_the_simulators_plant_is_the_designs_model(robot_file: Path | None) -> None:
    robot = load_robot(robot_file)
    a_sim, b_sim = simulator_linearisation(robot)
    model = wheeled_model(robot, 4)
    np.testing.assert_allclose(model.A, a_sim, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(model.B, b_sim, rtol=1e-6, atol=1e-9)
