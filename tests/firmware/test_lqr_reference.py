"""The firmware's LQR law, saturation, PWM duty and J against numpy on the same input."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest


def _error_feedback_duty(u_sat: np.ndarray, u_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The firmware's duty: in 1/64 steps, |u| / u_max * 255 plus the residual, rounded."""
    duty = np.empty_like(u_sat)
    forward = np.empty_like(u_sat)
    residual = 0
    for i, u in enumerate(u_sat.astype(np.float32)):
        want = int(np.float32(u) * np.float32(16320.0 / u_max)) + residual  # truncates to 0
        duty[i] = min(255, (abs(want) + 32) >> 6)
        forward[i] = float(want > 0)
        residual = want + int(duty[i]) * 64 if want < 0 else want - int(duty[i]) * 64
    return duty, forward


def _run_c(tools: Path, gains: list[float], weights: list[float], u_max: float, rows: np.ndarray):
    args = [f"{v:.9g}" for v in [*gains, *weights, u_max]]
    text = "\n".join(",".join(f"{v:.9g}" for v in row) for row in rows.tolist())
    out = subprocess.run(
        [str(tools / "lqr_cli"), *args], input=text, capture_output=True, text=True, check=True
    ).stdout
    return np.array([[float(v) for v in line.split(",")] for line in out.splitlines()])


@pytest.mark.parametrize(
    ("gains", "weights", "u_max"),
    [
        ([0.0, 0.0, 29.6942, 4.1158], [0.0, 0.0, 1650.0, 25.0, 3.0], 10.0),  # the paper's design
        ([0.0, 0.0, 46.5885, 6.2051], [0.0, 0.0, 1650.0, 25.0, 1.0], 4.0),  # Table 2 row 1
        ([-1.2, -3.4, 60.0, 7.5], [10.0, 5.0, 1700.0, 30.0, 2.0], 25.0),  # full state
    ],
)
def test_c_lqr_matches_numpy(
    host_tools: Path, gains: list[float], weights: list[float], u_max: float
) -> None:
    rng = np.random.default_rng(7)
    n = 2000
    dt_s = 0.002
    states = np.column_stack(
        [
            rng.normal(0.0, 0.3, n),  # x_m
            rng.normal(0.0, 0.5, n),  # xdot_mps
            rng.normal(0.0, 0.15, n),  # phi_rad (~8.6 deg rms: some saturate)
            rng.normal(0.0, 1.0, n),  # phidot_radps
        ]
    ).astype(np.float32)
    rows = np.column_stack([states.astype(float), np.full(n, dt_s)])
    c = _run_c(host_tools, gains, weights, u_max, rows)
    assert c.shape == (n, 5)

    x = states.astype(float)
    k = np.array(gains)
    q = np.diag(weights[:4])
    u = -(x @ k)
    u_sat = np.clip(u, -u_max, u_max)
    duty, forward = _error_feedback_duty(u_sat, u_max)
    j = np.cumsum((np.einsum("ij,jk,ik->i", x, q, x) + weights[4] * u_sat**2) * dt_s)

    np.testing.assert_allclose(c[:, 0], u, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(c[:, 1], u_sat, rtol=1e-5, atol=1e-5)
    assert np.any(np.abs(u) > u_max), "the input should exercise saturation"
    # Duty may differ by one count exactly at a rounding boundary (float32 vs float64).
    assert np.max(np.abs(c[:, 2] - duty)) <= 1
    assert np.mean(c[:, 2] == duty) > 0.99
    np.testing.assert_array_equal(c[:, 3], forward)
    # The mean duty is the mean u (error feedback), where plain rounding would lose < 1/2 step.
    signed = np.where(c[:, 3] == 1, c[:, 2], -c[:, 2])
    assert abs(signed.sum() - (u_sat / u_max * 255.0).sum()) <= 0.5 + n / 128
    # J is a float32 running sum of n terms: relative error grows like n * eps.
    np.testing.assert_allclose(c[:, 4], j, rtol=n * 6e-8)
