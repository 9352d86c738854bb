"""The firmware's C Kalman filter against filterpy on the same input, step by step.

The C filter (host-compiled ``kf_cli``) and ``filterpy.kalman.KalmanFilter`` run the
same model: x = [angle, bias], F = [[1, -dt], [0, 1]], B = [dt, 0], H = [1, 0],
Q = diag(q_angle, q_bias) * dt, R = r, from x = 0, P = 0. The C side is float32,
filterpy float64: the angles must agree to float32 precision.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter


def _signal(n: int, dt_s: float, seed: int) -> np.ndarray:
    """A robot rocking around upright: true angle, noisy accelerometer, biased noisy gyro."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt_s
    angle = 8.0 * np.sin(2 * np.pi * 0.7 * t) + 3.0 * np.sin(2 * np.pi * 2.3 * t)
    rate = np.gradient(angle, dt_s)
    acc = angle + rng.normal(0.0, 0.5, n)
    gyro = rate + 1.7 + rng.normal(0.0, 0.05, n)
    return np.column_stack([acc, gyro, np.full(n, dt_s)])


def _run_c(tools: Path, q_angle: float, q_bias: float, r: float, rows: np.ndarray) -> np.ndarray:
    text = "acc_angle_deg,gyro_rate_dps,dt_s\n" + "\n".join(
        f"{a:.9g},{g:.9g},{d:.9g}" for a, g, d in rows.astype(np.float32).tolist()
    )
    out = subprocess.run(
        [str(tools / "kf_cli"), repr(q_angle), repr(q_bias), repr(r)],
        input=text,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return np.array([[float(v) for v in line.split(",")] for line in out.splitlines()])


def _run_filterpy(q_angle: float, q_bias: float, r: float, rows: np.ndarray) -> np.ndarray:
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.zeros((2, 1))
    kf.P = np.zeros((2, 2))
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[r]])
    out = []
    for acc, gyro, dt in rows.astype(np.float32).astype(float).tolist():
        kf.F = np.array([[1.0, -dt], [0.0, 1.0]])
        kf.B = np.array([[dt], [0.0]])
        kf.Q = np.diag([q_angle * dt, q_bias * dt])
        kf.predict(u=np.array([[gyro]]))
        kf.update(np.array([[acc]]))
        out.append([kf.x[0, 0], kf.x[1, 0], kf.P[0, 0], kf.P[0, 1], kf.P[1, 0], kf.P[1, 1]])
    return np.array(out)


@pytest.mark.parametrize(
    ("q_angle", "q_bias", "r", "dt_s"),
    [
        (0.001, 0.003, 1.0, 0.002),  # the paper's choice at the default 500 Hz
        (0.001, 0.003, 0.03, 0.002),  # Lauszus' original R
        (0.4, 0.2, 100.0, 0.001),  # another of the paper's candidates, 1 kHz
        (0.01, 0.03, 50.0, 0.01),  # 100 Hz, the slowest loop rate
    ],
)
def test_c_filter_matches_filterpy(
    host_tools: Path, q_angle: float, q_bias: float, r: float, dt_s: float
) -> None:
    rows = _signal(3000, dt_s, seed=3)
    c = _run_c(host_tools, q_angle, q_bias, r, rows)
    ref = _run_filterpy(q_angle, q_bias, r, rows)
    assert c.shape == ref.shape == (3000, 6)
    # float32 carries ~7 significant digits; the estimate spans ~+-12 deg, the
    # recursion accumulates a few ulps per step but is contractive.
    angle_err = np.max(np.abs(c[:, 0] - ref[:, 0]))
    bias_err = np.max(np.abs(c[:, 1] - ref[:, 1]))
    assert angle_err < 5e-5, angle_err
    assert bias_err < 5e-5, bias_err
    np.testing.assert_allclose(c[:, 2:], ref[:, 2:], rtol=5e-5, atol=1e-9)
    # The filter does its job: much closer to the truth than the raw accelerometer.
    t = np.arange(3000) * dt_s
    truth = 8.0 * np.sin(2 * np.pi * 0.7 * t) + 3.0 * np.sin(2 * np.pi * 2.3 * t)
    if r >= 1.0:
        tail = slice(1000, None)
        assert np.std(c[tail, 0] - truth[tail]) < 0.5 * np.std(rows[tail, 0] - truth[tail])
