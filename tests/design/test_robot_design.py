"""Designs from a robot file: its weights, its model, stable for every shipped and test robot."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.design.model import wheeled_model
from groundstation.design.robot_design import design_for_robot, robot_model, robot_states
from groundstation.errors import DesignError
from groundstation.robot import Robot, load_robot

TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"
ROBOT_FILES = [None, TEST_ROBOTS / "heavy_tall.toml", TEST_ROBOTS / "lipo_2s.toml"]


def with_control(robot: Robot, **changes: Any) -> Robot:
    return replace(robot, control=replace(robot.control, **changes))


@pytest.mark.parametrize("robot_file", ROBOT_FILES, ids=lambda p: "paper" if p is None else p.stem)
@pytest.mark.parametrize("states", [2, 4])
@pytest.mark.parametrize("rate_hz", [None, 500.0])
def test_every_robot_file_designs_a_stable_law(
    robot_file: Path | None, states: int, rate_hz: float | None
) -> None:
    robot = load_robot(robot_file)
    design = design_for_robot(robot, states=states, rate_hz=rate_hz)
    assert design.stable
    assert design.model.dynamics == "wheeled"
    assert design.model.n_states == states
    # Checked independently of the design's own checks: A - B K on the continuous model.
    model = wheeled_model(robot, states)
    poles = np.linalg.eigvals(model.A - model.B @ np.array([design.K]))
    assert np.all(poles.real < -0.1)
    assert all(check.passed for check in design.checks)


def test_the_paper_file_as_a_cart_is_the_papers_table_3() -> None:
    design = design_for_robot(load_robot(), model="cart")
    assert [round(k, 4) for k in design.K] == [29.6942, 4.1158]
    assert design.model.dynamics == "cart"


def test_the_weights_come_from_the_file() -> None:
    robot = with_control(load_robot(), q11=1700.0, q22=30.0, r=1.0)
    design = design_for_robot(robot, model="cart")
    assert design.q == (1700.0, 30.0)
    assert design.r == 1.0
    assert [round(k, 4) for k in design.K] == [47.1937, 6.6090]  # Table 3, row 2


def test_states_follow_the_files_position_weights() -> None:
    paper = load_robot()
    assert robot_states(paper) == 2
    assert design_for_robot(paper).model.n_states == 2
    held = with_control(paper, q_x=1000.0, q_xdot=100.0)
    assert robot_states(held) == 4
    design = design_for_robot(held)
    assert design.q == (1000.0, 100.0, 1650.0, 25.0)
    assert robot_states(with_control(paper, q_xdot=1.0)) == 4


def test_four_states_without_position_weights_take_the_gentle_preset() -> None:
    design = design_for_robot(load_robot(), states=4)
    assert design.q == POSITION_HOLD_WEIGHTS
    assert design.K[0] < 0.0


def test_the_design_is_design_lqr_on_the_robots_model() -> None:
    robot = load_robot(TEST_ROBOTS / "heavy_tall.toml")
    expected = design_lqr((1650.0, 25.0), 3.0, model=robot_model(robot, 2), rate_hz=500.0)
    assert design_for_robot(robot, states=2, rate_hz=500.0) == expected


def test_the_heavy_robot_needs_more_gain() -> None:
    paper = design_for_robot(load_robot())
    heavy = design_for_robot(load_robot(TEST_ROBOTS / "heavy_tall.toml"), states=2)
    assert heavy.K[0] > paper.K[0]


def test_an_unknown_model_is_refused() -> None:
    with pytest.raises(DesignError, match="wheeled or cart, not 'bicycle'"):
        robot_model(load_robot(), 2, "bicycle")  # type: ignore[arg-type]
    with pytest.raises(DesignError, match="2 or 4 states, not 3"):
        robot_model(load_robot(), 3, "cart")
