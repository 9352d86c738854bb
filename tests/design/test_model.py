"""The paper's plant: Table 1 numbers, the erratum, eq. (15) and the contract's signs."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundstation.design.model import (
    DEFAULT_FRICTION_N_S_PER_M,
    PAPER_PLANT,
    PlantParams,
    full_model,
    model_for_states,
    reduced_model,
)
from groundstation.errors import DesignError

# Table 1, typed in from the paper (l_ and I_: E741 forbids the bare symbols).
M, m, l_, g, L = 0.285, 0.285, 0.0565, 9.8, 0.113
I_ = m * L**2
DEN = I_ * (M + m) + M * m * l_**2


def test_table_1_defaults() -> None:
    assert (PAPER_PLANT.M, PAPER_PLANT.m, PAPER_PLANT.l, PAPER_PLANT.g, PAPER_PLANT.L) == (
        M,
        m,
        l_,
        g,
        L,
    )
    inertia = PAPER_PLANT.I
    assert inertia == pytest.approx(0.003639165, rel=1e-12)
    assert PAPER_PLANT.b == DEFAULT_FRICTION_N_S_PER_M == 0.1


def test_reduced_model_matches_eq_19() -> None:
    model = reduced_model()
    assert round(float(model.A[1, 0]), 4) == 38.5447
    assert round(float(model.B[1, 0]), 4) == 6.9002
    np.testing.assert_array_equal(model.A[0], [0.0, 1.0])
    np.testing.assert_array_equal(model.C, [[1.0, 0.0]])
    assert model.states == ("phi_rad", "phi_dot_rad_s")
    assert model.gain_fields == ("k_phi", "k_phidot")


def test_input_entry_is_m_l_over_den_not_the_printed_m_l_squared() -> None:
    b2 = float(reduced_model().B[1, 0])
    assert b2 == pytest.approx(m * l_ / DEN, rel=1e-12)
    # eq. (15)/(17) as printed would give 0.39, 18x too small.
    assert abs(b2 - m * l_**2 / DEN) > 6.0


def test_matrices_are_read_only() -> None:
    model = full_model()
    with pytest.raises(ValueError, match="read-only"):
        model.A[0, 0] = 1.0


def test_full_model_entries_of_eq_15() -> None:
    b = 0.37
    model = full_model(replace(PAPER_PLANT, b=b))
    expected_a = [
        [0, 1, 0, 0],
        [0, -(I_ + m * l_**2) * b / DEN, m**2 * g * l_**2 / DEN, 0],
        [0, 0, 0, 1],
        [0, -m * l_ * b / DEN, m * g * l_ * (M + m) / DEN, 0],
    ]
    np.testing.assert_allclose(model.A, expected_a, rtol=1e-12)
    np.testing.assert_allclose(
        model.B.ravel(), [0, (I_ + m * l_**2) / DEN, 0, m * l_ / DEN], rtol=1e-12
    )
    assert model.gain_fields == ("k_x", "k_xdot", "k_phi", "k_phidot")


def test_phi_transfer_function_is_eq_13_with_i() -> None:
    # eq. (13) with (I + m l^2) for the printed (l + m l^2):
    # phi/u = m l s / (q s^3 + b (I + m l^2) s^2 - m g l (M + m) s - b m g l), q = DEN.
    # (The printed constant term b m g lacks the l; it follows from expanding (12).)
    b = 0.25
    model = full_model(replace(PAPER_PLANT, b=b))
    for s in (0.3 + 1.1j, 2.0 - 0.5j, 7.5 + 3.0j):
        resolvent = np.linalg.solve(s * np.eye(4) - model.A, model.B)
        phi_over_u = complex(resolvent[2, 0])
        eq13 = (m * l_ * s) / (
            DEN * s**3 + b * (I_ + m * l_**2) * s**2 - m * g * l_ * (M + m) * s - b * m * g * l_
        )
        assert phi_over_u == pytest.approx(eq13, rel=1e-10)


def test_reduced_model_is_the_phi_subsystem_without_friction() -> None:
    full = full_model(replace(PAPER_PLANT, b=0.0))
    reduced = reduced_model()
    np.testing.assert_allclose(full.A[2:, 2:], reduced.A, rtol=1e-12)
    np.testing.assert_allclose(full.B[2:], reduced.B, rtol=1e-12)
    np.testing.assert_array_equal(full.A[2:, :2], np.zeros((2, 2)))


def test_signs_of_the_hardware_contract() -> None:
    model = full_model()
    x_ddot, phi_ddot = 1, 3
    # A forward force accelerates the cart forward and rotates the body backward (phi > 0).
    assert model.B[x_ddot, 0] > 0.0
    assert model.B[phi_ddot, 0] > 0.0
    # Leaning backward, gravity tilts it further back and pushes the cart forward.
    assert model.A[phi_ddot, 2] > 0.0
    assert model.A[x_ddot, 2] > 0.0
    # Friction brakes a forward-rolling cart.
    assert model.A[x_ddot, 1] < 0.0


def test_open_loop_poles() -> None:
    poles = np.sort(np.linalg.eigvals(reduced_model().A).real)
    root = math.sqrt(m * g * l_ * (M + m) / DEN)
    np.testing.assert_allclose(poles, [-root, root], rtol=1e-12)


@pytest.mark.parametrize(
    ("name", "value"),
    [("M", 0.0), ("m", -1.0), ("l", math.nan), ("g", math.inf), ("I", 0.0), ("b", -0.1)],
)
def test_bad_plant_parameters_are_refused(name: str, value: float) -> None:
    with pytest.raises(DesignError, match=name):
        replace(PAPER_PLANT, **{name: value})


def test_zero_friction_is_allowed() -> None:
    assert PlantParams(b=0.0).b == 0.0


def test_model_for_states() -> None:
    assert model_for_states(2).kind == "reduced"
    assert model_for_states(4).kind == "full"
    with pytest.raises(DesignError, match="2 or 4 states"):
        model_for_states(3)
