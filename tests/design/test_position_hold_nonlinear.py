"""Issue 9's acceptance for the default 4-state design on the nonlinear robot (not the model).

Released at 5 deg, pushed (phi_dot += 1 rad/s) at 5 s, u clamped to the default u_max of
10 N and held for each 2 ms loop (the discrete design at the firmware's 500 Hz).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.design.model import PAPER_PLANT
from tests.design.nonlinear_plant import rk4_step

LOOP_S = 0.002
PUSH_AT_S = 5.0
U_MAX_N = 10.0


def run(gains: tuple[float, ...], seconds: float) -> tuple[np.ndarray, np.ndarray]:
    state = (0.0, 0.0, math.radians(5.0), 0.0)
    steps = round(seconds / LOOP_S)
    push_step = round(PUSH_AT_S / LOOP_S)
    t = np.arange(steps) * LOOP_S
    states = np.empty((steps, 4))
    for k in range(steps):
        if k == push_step:
            state = (state[0], state[1], state[2], state[3] + 1.0)
        states[k] = state
        u = -sum(g * s for g, s in zip(gains, state, strict=True))
        state = rk4_step(PAPER_PLANT, state, max(-U_MAX_N, min(U_MAX_N, u)), LOOP_S)
    return t, states


def settled_after_s(t: np.ndarray, signal: np.ndarray, band: float, start_s: float, end_s: float):
    """Time after start_s from which |signal| stays inside the band until end_s."""
    window = (t >= start_s) & (t < end_s)
    outside = np.flatnonzero(np.abs(signal[window]) > band)
    if outside.size == 0:
        return 0.0
    assert outside[-1] + 1 < window.sum(), "never settled inside the window"
    return float(t[window][outside[-1] + 1] - start_s)


@pytest.fixture(scope="module")
def paper_run() -> tuple[np.ndarray, np.ndarray]:
    paper = design_lqr((1650.0, 25.0), 3.0, rate_hz=500.0)
    return run((0.0, 0.0, *paper.K), 14.0)


@pytest.fixture(scope="module")
def hold_run() -> tuple[np.ndarray, np.ndarray]:
    return run(design_lqr(POSITION_HOLD_WEIGHTS, 3.0, rate_hz=500.0).K, 60.0)


def test_the_paper_mode_drifts(paper_run: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = paper_run
    assert settled_after_s(t, x[:, 2], math.radians(1.0), 0.0, PUSH_AT_S) < 0.3
    assert abs(x[-1, 0]) > 3.0  # metres away after 14 s: the drift issue 9 is about


def test_position_hold_returns_and_stays(hold_run: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = hold_run
    assert settled_after_s(t, x[:, 2], math.radians(1.0), 0.0, PUSH_AT_S) < 0.3
    # Back within 5 cm of the start after the push, and no drift for the rest of the minute.
    assert settled_after_s(t, x[:, 0], 0.05, PUSH_AT_S, 60.0) < 20.0
    assert np.max(np.abs(x[t > 40.0, 0])) < 0.01


def test_push_recovery_no_slower_than_the_paper_by_half(
    paper_run: tuple[np.ndarray, np.ndarray], hold_run: tuple[np.ndarray, np.ndarray]
) -> None:
    band = math.radians(1.0)
    t, x = paper_run
    paper_s = settled_after_s(t, x[:, 2], band, PUSH_AT_S, PUSH_AT_S + 3.0)
    t, x = hold_run
    hold_s = settled_after_s(t, x[:, 2], band, PUSH_AT_S, PUSH_AT_S + 3.0)
    assert paper_s == pytest.approx(0.18, abs=0.03)
    assert hold_s <= 1.5 * paper_s
