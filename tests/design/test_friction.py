"""Friction identification on a simulated nonlinear cart-pendulum with a known b."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundstation.design.friction import identify_friction
from groundstation.design.lqr import design_lqr
from groundstation.design.model import PAPER_PLANT, PlantParams, full_model
from groundstation.errors import DesignError
from tests.design.nonlinear_plant import rk4_step

ENCODER_STEP_M = 2 * math.pi * 0.0325 / 1496  # one encoder count of the default robot
# A stiff position hold on the cart (the stiff preset before it was tuned for the DC robot's
# friction): it tracks the sine with the wheels moving, and saturates only in part at 2.5 N.
HOLD_WEIGHTS = (1000.0, 100.0, 1650.0, 25.0)


def simulate(
    plant: PlantParams,
    *,
    seconds: float,
    amplitude_m: float,
    u_max_n: float = 10.0,
    phi0_deg: float = 3.0,
    frequency_hz: float = 0.4,
):
    """The nonlinear robot (``nonlinear_plant``) in position hold, tracking a sine.

    RK4 at 500 Hz, a sample per step with encoder quantisation and tilt noise. The recorded u
    is the commanded one; the plant gets it clamped to u_max_n, as from the firmware.
    """
    gains = design_lqr(HOLD_WEIGHTS, 3.0, model=full_model(plant)).K
    rng = np.random.default_rng(11)

    h = 2e-3
    state = (0.0, 0.0, math.radians(phi0_deg), 0.0)
    rows = []
    for k in range(int(seconds / h)):
        t = k * h
        w = 2 * math.pi * frequency_hz
        ref = (amplitude_m * math.sin(w * t), amplitude_m * w * math.cos(w * t), 0.0, 0.0)
        commanded = -sum(g * (s - r) for g, s, r in zip(gains, state, ref, strict=True))
        u = max(-u_max_n, min(u_max_n, commanded))
        x_meas = round(state[0] / ENCODER_STEP_M) * ENCODER_STEP_M
        phi_meas = state[2] + rng.normal(0.0, math.radians(0.05))
        rows.append((t, x_meas, phi_meas, commanded))
        state = rk4_step(plant, state, u, h)
    return np.array(rows).T


@pytest.mark.parametrize("b", [0.0, 0.1, 0.5])
def test_identifies_b_from_a_recording(b: float) -> None:
    plant = replace(PAPER_PLANT, b=b)
    t, x, phi, u = simulate(plant, seconds=15.0, amplitude_m=0.3)
    fit = identify_friction(t, x, phi, u, plant=plant, u_max_n=10.0)
    assert fit.velocity_rms_m_s > 0.3
    assert fit.b_n_s_per_m == pytest.approx(b, abs=0.03)
    assert fit.std_error_n_s_per_m < 0.01
    assert fit.samples_used > 7000


def test_saturated_samples_are_left_out() -> None:
    plant = replace(PAPER_PLANT, b=0.3)
    # The drive delivers at most 2.5 N: about 4 % of the commanded u is clamped.
    t, x, phi, u = simulate(plant, seconds=10.0, amplitude_m=0.3, u_max_n=2.5, phi0_deg=0.0)
    assert 0.02 < np.mean(np.abs(u) >= 2.5) < 0.1
    fit = identify_friction(t, x, phi, u, plant=plant, u_max_n=2.5)
    assert fit.b_n_s_per_m == pytest.approx(0.3, abs=0.01)
    assert fit.samples_used < t.size - 150
    # Taking the commanded u at face value overestimates b.
    naive = identify_friction(t, x, phi, u, plant=plant)
    assert naive.b_n_s_per_m > 0.33


def test_standing_still_is_not_identifiable() -> None:
    t = np.arange(2000) * 0.002
    rng = np.random.default_rng(0)
    x = np.round(rng.normal(0.0, 1e-4, t.size) / ENCODER_STEP_M) * ENCODER_STEP_M
    with pytest.raises(DesignError, match="barely moved"):
        identify_friction(t, x, np.zeros(t.size), np.zeros(t.size))


@pytest.mark.parametrize(
    ("t", "message"),
    [
        (np.array([0.0, 0.002, 0.001, 0.003]), "strictly increasing"),
        (np.array([0.0, 0.002, 0.004, 0.010]), "not near-uniform"),
    ],
)
def test_bad_time_axes(t: np.ndarray, message: str) -> None:
    zeros = np.zeros(t.size)
    with pytest.raises(DesignError, match=message):
        identify_friction(t, zeros, zeros, zeros)


def test_window_longer_than_the_recording() -> None:
    t = np.arange(20) * 0.002
    zeros = np.zeros(t.size)
    with pytest.raises(DesignError, match="window is 51 samples"):
        identify_friction(t, zeros, zeros, zeros)


def test_length_mismatch() -> None:
    t = np.arange(200) * 0.002
    with pytest.raises(DesignError, match="phi_rad has 10 samples"):
        identify_friction(t, np.zeros(200), np.zeros(10), np.zeros(200))
