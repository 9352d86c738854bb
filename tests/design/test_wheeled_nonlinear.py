"""Every robot file's own design on its nonlinear wheeled model (not the linear one it was made on).

The README's nonlinear equations (checked against the Lagrangian in test_wheeled_model.py),
RK4 with u held for each loop period, the discrete design at the file's loop_hz, u clamped at
the file's u_max_n, the motors an ideal torque source (the firmware's drive delivers u; the
motors' electrics are the simulator's). Released at 5 deg, pushed (phi_dot += 1 rad/s) at 5 s:
the issue's acceptance figures, here on the model.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.design.model import WheeledParams
from groundstation.design.robot_design import design_for_robot, robot_model
from groundstation.robot import Robot, load_robot
from tests.design.wheeled_plant import rk4_step

TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"
ROBOT_FILES = [None, TEST_ROBOTS / "heavy_tall.toml", TEST_ROBOTS / "lipo_2s.toml"]
PUSH_AT_S = 5.0
BAND_RAD = math.radians(1.0)


def run(robot: Robot, gains: tuple[float, ...], seconds: float) -> tuple[np.ndarray, ...]:
    params = WheeledParams.from_robot(robot)
    loop_s = 1.0 / robot.control.loop_hz
    u_max = robot.control.u_max_n
    k4 = gains if len(gains) == 4 else (0.0, 0.0, *gains)
    state = (0.0, 0.0, math.radians(5.0), 0.0)
    steps = round(seconds / loop_s)
    t = np.arange(steps) * loop_s
    states = np.empty((steps, 4))
    u_n = np.empty(steps)
    for k in range(steps):
        if k == round(PUSH_AT_S / loop_s):
            state = (state[0], state[1], state[2], state[3] + 1.0)
        states[k] = state
        u = max(-u_max, min(u_max, -sum(g * s for g, s in zip(k4, state, strict=True))))
        u_n[k] = u
        state = rk4_step(params, state, u, loop_s)
    return t, states, u_n


def settled_after_s(t: np.ndarray, signal: np.ndarray, band: float, start_s: float, end_s: float):
    """Time after start_s from which |signal| stays inside the band until end_s."""
    window = (t >= start_s) & (t < end_s)
    outside = np.flatnonzero(np.abs(signal[window]) > band)
    if outside.size == 0:
        return 0.0
    assert outside[-1] + 1 < window.sum(), "never settled inside the window"
    return float(t[window][outside[-1] + 1] - start_s)


@pytest.mark.parametrize("robot_file", ROBOT_FILES, ids=lambda p: "paper" if p is None else p.stem)
def test_the_files_paper_law_balances_and_recovers(robot_file: Path | None) -> None:
    robot = load_robot(robot_file)
    design = design_for_robot(robot, states=2, rate_hz=robot.control.loop_hz)
    assert design.model.n_states == 2
    t, x, u = run(robot, design.K, 8.0)
    assert settled_after_s(t, x[:, 2], BAND_RAD, 0.0, PUSH_AT_S) < 0.5
    assert settled_after_s(t, x[:, 2], BAND_RAD, PUSH_AT_S, 8.0) < 0.5
    saturated_s = np.sum(np.abs(u[t >= PUSH_AT_S]) >= robot.control.u_max_n) / robot.control.loop_hz
    assert saturated_s <= 0.05


@pytest.mark.parametrize("robot_file", ROBOT_FILES, ids=lambda p: "paper" if p is None else p.stem)
def test_the_files_position_hold_comes_back(robot_file: Path | None) -> None:
    robot = load_robot(robot_file)
    # The gentle preset's position weights on the file's tilt weights (a file may hold
    # position more stiffly: heavy_tall does, leaning longer after a push).
    c = robot.control
    weights = (*POSITION_HOLD_WEIGHTS[:2], c.q11, c.q22)
    design = design_lqr(weights, c.r, model=robot_model(robot, 4), rate_hz=c.loop_hz)
    t, x, _ = run(robot, design.K, 40.0)
    assert settled_after_s(t, x[:, 2], BAND_RAD, PUSH_AT_S, 8.0) < 0.5
    assert settled_after_s(t, x[:, 0], 0.05, PUSH_AT_S, 40.0) < 30.0
    assert np.max(np.abs(x[t > 35.0, 0])) < 0.05
