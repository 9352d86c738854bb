"""Issue 4's numbers checked with an independent model of the loop (``balance_model``).

The issue's model run (R = 1: Kalman within ~0.55 deg RMS, a 1 rad/s push
recovered in ~0.5 s; R = 0.03: 9-17 deg RMS, never settles) is reproduced
only with the cart acceleration entering the accelerometer angle with the
wrong sign (phi - x''/g). With the specific force the chip really measures
(phi + (x'' - h phi'')/g, hardware contract axes) the paper's design has a
slow unstable mode, which the firmware's wheel-acceleration compensation
removes. Pure Python, no simulator.
"""

from __future__ import annotations

import math

import pytest

from .balance_model import loop_rate, simulate


def test_the_paper_design_is_unstable_with_the_real_accelerometer() -> None:
    assert loop_rate(1.0).real == pytest.approx(0.70, abs=0.02)
    assert loop_rate(0.03).real == pytest.approx(1.19, abs=0.02)


def test_the_issue_contrast_is_that_of_a_sign_error() -> None:
    assert loop_rate(1.0, accel_sign=-1).real < 0.05  # the drift mode only
    wrong_003 = loop_rate(0.03, accel_sign=-1)
    assert wrong_003.real > 5.0  # an oscillation that grows: "never settled"
    assert abs(wrong_003.imag) / (2 * math.pi) == pytest.approx(2.5, abs=0.3)


def test_wheel_acceleration_compensation_leaves_only_the_drift_mode() -> None:
    drift = loop_rate(1.0, accel_sign=0.0, h=0.0)  # an accelerometer sensing gravity only
    assert 0.0 < drift.real < 0.06  # wheel speed creeps (friction, no x feedback): ~25 s
    assert loop_rate(1.0, compensate=True).real == pytest.approx(drift.real, abs=0.005)
    assert loop_rate(0.03, compensate=True).real == pytest.approx(drift.real, abs=0.005)


def test_a_back_emf_motor_destabilises_the_paper_design() -> None:
    # 25GA370 at 34:1 and 12 V: ~1 m/s no-load, stall force u_max = 10 N (10 N s/m of damping)
    assert loop_rate(1.0, compensate=True, vnl=1.0).real > 2.0
    assert loop_rate(1.0, vnl=1.0).real > 2.5


def test_nonlinear_runs_reproduce_the_issue_only_with_the_sign_error() -> None:
    wrong = simulate(1.0, accel_sign=-1, push=(4.0, 1.0), t_end_s=7.0)
    rms = wrong.kf_rms_deg(wrong.released_t_s, wrong.t[-1])
    assert 0.2 < rms < 1.0  # the issue: ~0.55 deg
    assert 0.3 < wrong.recovery_s() < 0.7  # the issue: ~0.5 s
    corrupt = abs(wrong.acc_deg - wrong.phi_deg)[wrong.t > wrong.released_t_s].max()
    assert corrupt > 30.0  # the issue: 50-70 deg
    wrong_003 = simulate(0.03, accel_sign=-1, t_end_s=4.0)
    assert wrong_003.kf_rms_deg(wrong_003.released_t_s, wrong_003.t[-1]) > 5.0  # 9-17 deg
    assert abs(wrong_003.phi_deg[-250:]).max() > 10.0

    real = simulate(1.0, push=(4.0, 1.0), t_end_s=7.0)
    assert real.recovery_s() == math.inf  # the slow mode: the push is not recovered

    fixed = simulate(1.0, compensate=True, push=(4.0, 1.0), t_end_s=7.0)
    assert fixed.recovery_s() < 0.3
    late = (fixed.t > fixed.released_t_s + 3.0) & (fixed.t < fixed.push_t_s)
    assert abs(fixed.phi_deg[late]).max() < 0.2
    fixed_003 = simulate(0.03, compensate=True, push=(4.0, 1.0), t_end_s=7.0)
    assert fixed_003.recovery_s() > 2 * fixed.recovery_s()
    window = (fixed.released_t_s, fixed.push_t_s)
    assert fixed_003.kf_rms_deg(*window) > 2 * fixed.kf_rms_deg(*window)
