"""The wheeled linear model: against its Lagrangian, its limits and the contract's numbers."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundstation.design.model import (
    PAPER_PLANT,
    WheeledParams,
    full_model,
    reduced_model,
    wheeled_model,
)
from groundstation.errors import DesignError
from groundstation.robot import load_robot
from tests.design.wheeled_plant import (
    closed_form_accelerations,
    lagrangian_accelerations,
    numerical_linearisation,
)

TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"
ROBOT_FILES = [None, TEST_ROBOTS / "heavy_tall.toml", TEST_ROBOTS / "lipo_2s.toml"]


def paper_drive(**changes: Any) -> WheeledParams:
    """paper.toml's parameters, with some replaced."""
    return replace(WheeledParams.from_robot(load_robot()), **changes)


def test_the_contract_numbers_for_paper_toml() -> None:
    params = WheeledParams.from_robot(load_robot())
    assert (params.r, params.G, params.J_r, params.J_w) == (0.0325, 34.0, 5.0e-7, 3.2e-5)
    assert params.body_base == replace(PAPER_PLANT, I=0.003639165)  # Table 1, as the file types it
    assert params.a == pytest.approx(1.694, abs=1e-3)
    assert params.c == pytest.approx(-0.0184, abs=5e-5)
    model = wheeled_model(load_robot(), 2)
    assert model.A[1, 0] == pytest.approx(29.0, abs=0.05)
    assert model.B[1, 0] == pytest.approx(3.98, abs=0.005)
    assert model.dynamics == "wheeled"
    assert model.kind == "reduced"


def test_massless_wheels_and_rotors_more_than_double_the_input() -> None:
    # The numbers: b2 = 6.90 as a cart, 14.84 as a wheeled robot (J_r = J_w = 0).
    massless = WheeledParams(body_base=PAPER_PLANT, r=0.0325, G=34.0, J_r=0.0, J_w=0.0)
    wheeled = wheeled_model(massless, 2)
    cart = reduced_model()
    assert round(float(cart.B[1, 0]), 2) == 6.90
    assert round(float(wheeled.B[1, 0]), 2) == 14.84
    # The body's own dynamics do not change: a21 is the cart's without rotors.
    assert wheeled.A[1, 0] == pytest.approx(float(cart.A[1, 0]), rel=1e-12)
    # b2 = (r + c/a) / (d - c^2/a): the cart's m l/den plus the reaction torque's r/(d - c^2/a).
    p = PAPER_PLANT
    reaction = 0.0325 / (p.I + p.m * p.l**2 - (p.m * p.l) ** 2 / (p.M + p.m))
    assert wheeled.B[1, 0] == pytest.approx(float(cart.B[1, 0]) + reaction, rel=1e-12)


def test_a_vanishing_wheel_is_the_cart() -> None:
    # With no inertia in the drive and r -> 0 the motors' reaction on the body vanishes.
    tiny = WheeledParams(body_base=PAPER_PLANT, r=1e-9, G=34.0, J_r=0.0, J_w=0.0)
    for n, cart in ((2, reduced_model()), (4, full_model())):
        wheeled = wheeled_model(tiny, n)
        np.testing.assert_allclose(wheeled.A, cart.A, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(wheeled.B, cart.B, rtol=1e-6, atol=1e-9)


def test_a_direct_drive_rotor_is_just_more_wheel() -> None:
    # G = 1: the rotor turns with the wheel, so it adds 2 J_r to the wheels' inertia.
    rotor = wheeled_model(paper_drive(G=1.0, J_r=2e-5, J_w=0.0), 4)
    wheel = wheeled_model(paper_drive(G=1.0, J_r=0.0, J_w=4e-5), 4)
    np.testing.assert_allclose(rotor.A, wheel.A, rtol=1e-12)
    np.testing.assert_allclose(rotor.B, wheel.B, rtol=1e-12)


@pytest.mark.parametrize("robot_file", ROBOT_FILES, ids=lambda p: "paper" if p is None else p.stem)
def test_against_the_lagrangian_by_finite_differences(robot_file: Path | None) -> None:
    params = WheeledParams.from_robot(load_robot(robot_file))
    a_num, b_num = numerical_linearisation(params)
    model = wheeled_model(params, 4)
    np.testing.assert_allclose(model.A, a_num, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(model.B, b_num, rtol=1e-9, atol=1e-12)
    reduced = wheeled_model(params, 2)
    assert reduced.A[1, 0] == pytest.approx(a_num[3, 2], rel=1e-6)
    assert reduced.B[1, 0] == pytest.approx(b_num[3, 0], rel=1e-9)


@pytest.mark.parametrize(
    ("q", "v", "u"),
    [
        ((0.0, 0.3), (0.5, -2.0), 1.5),
        ((1.0, -0.6), (-1.2, 4.0), -7.0),
        ((0.0, 0.0), (0.0, 0.0), 3.0),
    ],
)
def test_the_readmes_nonlinear_model_is_the_lagrangians(
    q: tuple[float, float], v: tuple[float, float], u: float
) -> None:
    params = WheeledParams.from_robot(load_robot(TEST_ROBOTS / "heavy_tall.toml"))
    qa, va = np.array(q), np.array(v)
    np.testing.assert_allclose(
        closed_form_accelerations(params, qa, va, u),
        lagrangian_accelerations(params, qa, va, u),
        rtol=1e-7,
        atol=1e-7,
    )


def test_signs() -> None:
    model = wheeled_model(load_robot(), 4)
    # Gravity tips a backward lean further back; a forward push (u > 0) drives the base
    # forward and turns the body backward, so u = -K x with positive k_phi catches a lean.
    assert model.A[3, 2] > 0.0
    assert model.B[1, 0] > 0.0
    assert model.B[3, 0] > 0.0
    # Friction slows the base.
    assert model.A[1, 1] < 0.0


def test_the_four_state_model_contains_the_two_state_one_without_friction() -> None:
    params = paper_drive()
    frictionless = replace(params, body_base=replace(params.body_base, b=0.0))
    full = wheeled_model(frictionless, 4)
    reduced = wheeled_model(params, 2)
    np.testing.assert_allclose(full.A[2:, 2:], reduced.A, rtol=1e-12)
    np.testing.assert_allclose(full.B[2:], reduced.B, rtol=1e-12)
    np.testing.assert_array_equal(full.A[2:, :2], 0.0)


def test_robot_and_params_give_the_same_model() -> None:
    robot = load_robot()
    assert wheeled_model(robot, 4) == wheeled_model(WheeledParams.from_robot(robot), 4)


def test_the_cart_models_are_unchanged() -> None:
    assert reduced_model().dynamics == "cart"
    assert round(float(reduced_model().B[1, 0]), 4) == 6.9002
    assert round(float(full_model().A[3, 2]), 4) == 38.5447


@pytest.mark.parametrize("n_states", [0, 3, 5])
def test_other_state_counts(n_states: int) -> None:
    with pytest.raises(DesignError, match=f"2 or 4 states, not {n_states}"):
        wheeled_model(load_robot(), n_states)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"r": 0.0}, "wheel radius r = 0.0 m must be > 0"),
        ({"G": 0.5}, "gear ratio G = 0.5 must be >= 1"),
        ({"J_r": -1e-7}, "inertia J_r = -1e-07 must be >= 0"),
        ({"J_w": math.nan}, "J_w = nan is not finite"),
    ],
)
def test_bad_parameters(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(DesignError, match=message):
        paper_drive(**changes)
