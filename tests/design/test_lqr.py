"""LQR design: the paper's Tables 2 and 3, closed-form oracles, validation, the 4-state design."""

from __future__ import annotations

import math
from dataclasses import replace

import control
import numpy as np
import pytest

from groundstation.design.lqr import (
    POSITION_HOLD_WEIGHTS,
    design_lqr,
    validate_gains,
)
from groundstation.design.model import PAPER_PLANT, LinearModel, full_model, reduced_model
from groundstation.errors import DesignError
from protocol.spec import PARAM_FIELDS

# Tables 2 and 3 of the paper: (Q11, Q22, R) -> (K1, K2).
PAPER_ROWS = [
    (1650.0, 25.0, 1.0, 46.5885, 6.2051),
    (1700.0, 30.0, 1.0, 47.1937, 6.6090),
    (1750.0, 35.0, 1.0, 47.7903, 6.9894),
    (1650.0, 25.0, 2.0, 34.8470, 4.7540),
    (1650.0, 25.0, 3.0, 29.6942, 4.1158),
]

BOUNDS = {p.name: (p.min, p.max) for p in PARAM_FIELDS}

# A stiff position loop on the paper's cart (the stiff preset until it was tuned for the
# DC robot's friction, which needs 10x the position weight and more than u_max on a push).
CART_STIFF_WEIGHTS = (1000.0, 100.0, 1650.0, 25.0)


def closed_form(q1: float, q2: float, r: float) -> tuple[float, float, float]:
    """K1, K2 and P11 of A = [[0, 1], [a, 0]], B = [0, b]' solved by hand.

    ARE entries: (1,1) 2 a p12 - b^2 p12^2 / r + q1 = 0, (2,2) 2 p12 - b^2 p22^2 / r + q2 = 0,
    (1,2) p11 + a p22 - b^2 p12 p22 / r = 0; K = (b / r) [p12, p22].
    """
    model = reduced_model()
    a, b = float(model.A[1, 0]), float(model.B[1, 0])
    p12 = r * (a + math.sqrt(a * a + b * b * q1 / r)) / (b * b)
    p22 = math.sqrt(r * (2.0 * p12 + q2)) / b
    p11 = b * b * p12 * p22 / r - a * p22
    return b * p12 / r, b * p22 / r, p11


@pytest.mark.parametrize(("q11", "q22", "r", "k1", "k2"), PAPER_ROWS)
def test_reproduces_tables_2_and_3(q11: float, q22: float, r: float, k1: float, k2: float) -> None:
    design = design_lqr((q11, q22), r)
    assert [round(k, 4) for k in design.K] == [k1, k2]
    assert design.stable
    assert design.gain_fields == ("k_phi", "k_phidot")
    assert design.gains == {
        "k_x": 0.0,
        "k_xdot": 0.0,
        "k_phi": design.K[0],
        "k_phidot": design.K[1],
    }


@pytest.mark.parametrize(("q11", "q22", "r"), [(row[0], row[1], row[2]) for row in PAPER_ROWS])
def test_matches_closed_form_riccati(q11: float, q22: float, r: float) -> None:
    k1, k2, p11 = closed_form(q11, q22, r)
    design = design_lqr((q11, q22), r, initial_tilt_deg=5.0)
    gains, riccati = design.K, design.P
    assert gains == pytest.approx((k1, k2), rel=1e-9)
    assert riccati[0][0] == pytest.approx(p11, rel=1e-9)
    assert design.cost_x0 == pytest.approx(p11 * math.radians(5.0) ** 2, rel=1e-9)


def test_closed_loop_poles_damping_and_settling() -> None:
    design = design_lqr((1650.0, 25.0), 3.0)
    model = reduced_model()
    k = np.array([design.K])
    expected = np.sort(np.linalg.eigvals(model.A - model.B @ k).real)
    np.testing.assert_allclose(np.sort([p.real for p in design.poles]), expected, rtol=1e-9)
    # Both poles real (overdamped): damping 1, natural frequency |p|.
    assert design.damping == pytest.approx((1.0, 1.0))
    assert sorted(design.natural_freq_rad_s) == pytest.approx(sorted(-expected), rel=1e-9)
    slowest = float(np.max(expected))
    assert design.settling_time_s == pytest.approx(math.log(50.0) / -slowest, rel=1e-12)
    assert design.settling_time_s == pytest.approx(0.4736, abs=1e-4)

    # The true 2 % settling time of a 5 deg release lies between the estimate and 1.5x it.
    t = np.linspace(0.0, 2.0, 20001)
    closed = control.ss(model.A - model.B @ k, model.B, np.eye(2), 0.0)
    phi = control.initial_response(closed, T=t, X0=[math.radians(5.0), 0.0]).outputs[0]
    outside = np.nonzero(np.abs(phi) > 0.02 * math.radians(5.0))[0]
    settled_s = float(t[outside[-1] + 1])
    assert design.settling_time_s < settled_s < 1.5 * design.settling_time_s


def test_cost_x0_is_the_integrated_cost_of_the_closed_loop() -> None:
    q, r = (1650.0, 25.0), 3.0
    design = design_lqr(q, r, initial_tilt_deg=8.0)
    model = reduced_model()
    k = np.array([design.K])
    t = np.linspace(0.0, 4.0, 40001)
    closed = control.ss(model.A - model.B @ k, model.B, np.eye(2), 0.0)
    x = control.initial_response(closed, T=t, X0=[math.radians(8.0), 0.0]).outputs
    u = -(k @ x)[0]
    integrand = q[0] * x[0] ** 2 + q[1] * x[1] ** 2 + r * u**2
    cost = float(np.trapezoid(integrand, t))
    assert design.cost_x0 == pytest.approx(cost, rel=1e-5)


def test_discrete_design_cost_is_the_firmware_sum() -> None:
    q, r, rate_hz = (1650.0, 25.0), 3.0, 500.0
    design = design_lqr(q, r, rate_hz=rate_hz)
    assert design.discrete
    assert all(abs(p) < 1.0 for p in design.poles)
    dt = 1.0 / rate_hz
    sampled = control.c2d(reduced_model().to_ss(), dt, method="zoh")
    k = np.array(design.K)
    x = np.array([math.radians(5.0), 0.0])
    total = 0.0
    for _ in range(5000):  # 10 s: the state is ~1e-30 of where it started
        u = -float(k @ x)
        total += (q[0] * x[0] ** 2 + q[1] * x[1] ** 2 + r * u * u) * dt
        x = sampled.A @ x + sampled.B[:, 0] * u
    assert design.cost_x0 == pytest.approx(total, rel=1e-9)


def test_discrete_design_approaches_continuous() -> None:
    continuous = design_lqr((1650.0, 25.0), 3.0)
    at_500 = design_lqr((1650.0, 25.0), 3.0, rate_hz=500.0)
    at_1000 = design_lqr((1650.0, 25.0), 3.0, rate_hz=1000.0)
    err_500 = abs(at_500.K[0] - continuous.K[0])
    err_1000 = abs(at_1000.K[0] - continuous.K[0])
    assert err_1000 < err_500 < 0.03 * continuous.K[0]
    # The s-plane equivalents of the z-poles sit on the continuous poles.
    np.testing.assert_allclose(
        sorted(p.real for p in at_500.poles_s), sorted(p.real for p in continuous.poles), rtol=1e-3
    )
    assert at_500.cost_x0 == pytest.approx(continuous.cost_x0, rel=0.01)


def test_designs_are_values() -> None:
    first, second = design_lqr((1650.0, 25.0), 3.0), design_lqr((1650.0, 25.0), 3.0)
    assert first == second
    assert hash(first) == hash(second)
    assert first != design_lqr((1650.0, 25.0), 2.0)
    assert len({first, second}) == 1
    assert first.model == reduced_model()
    assert full_model() != full_model(replace(PAPER_PLANT, b=0.2))


def test_checks_that_ran_are_listed() -> None:
    design = design_lqr((1650.0, 25.0), 3.0, rate_hz=500.0)
    names = [c.name for c in design.checks]
    for expected in (
        "weights finite",
        "Q positive semidefinite",
        "R > 0",
        "weights in firmware bounds",
        "loop rate",
        "(A, B) stabilisable",
        "closed loop stable",
        "K in firmware bounds",
    ):
        assert expected in names
    assert all(c.passed for c in design.checks)


@pytest.mark.parametrize(
    ("q", "r", "rate_hz", "message"),
    [
        ((math.nan, 25.0), 3.0, None, "q_phi = nan is not finite"),
        ((1650.0, math.inf), 3.0, None, "q_phidot = inf is not finite"),
        ((1650.0, 25.0), math.nan, None, "r = nan is not finite"),
        ((1650.0, -1.0), 3.0, None, "not positive semidefinite: q_phidot = -1"),
        ((1650.0, 25.0), 0.0, None, "R = 0 must be > 0"),
        ((1650.0, 25.0), -3.0, None, "R = -3 must be > 0"),
        ((1650.0, 25.0), 1e-5, None, "outside the firmware's bounds"),
        ((2e6, 25.0), 3.0, None, "q_phi = 2e+06 is outside"),
        ((1650.0,), 3.0, None, "needs 2 .* or 4 .* diagonal weights, got 1"),
        ((1650.0, 25.0), 3.0, 0.0, "must be finite and > 0"),
        ((1650.0, 25.0), 3.0, 50.0, "outside the firmware's loop_hz bounds"),
        # K1 ~ 1.4e4: stabilising, but the firmware would refuse it.
        ((1e6, 0.0), 1e-4, None, "gain k_phi = "),
    ],
)
def test_invalid_designs_raise_with_the_reason(
    q: tuple[float, ...], r: float, rate_hz: float | None, message: str
) -> None:
    with pytest.raises(DesignError, match=message.replace("+", r"\+")) as info:
        design_lqr(q, r, rate_hz=rate_hz)
    assert "\n" not in str(info.value)


def test_weights_must_fit_the_given_model() -> None:
    with pytest.raises(DesignError, match="needs 2 diagonal weights for the reduced model"):
        design_lqr(POSITION_HOLD_WEIGHTS, 3.0, model=reduced_model())


def test_unstabilisable_model_is_refused() -> None:
    plant = reduced_model()
    frozen_zero = np.zeros((2, 1))
    frozen_zero.setflags(write=False)
    no_input = LinearModel(
        A=plant.A,
        B=frozen_zero,
        C=plant.C,
        states=plant.states,
        gain_fields=plant.gain_fields,
        weight_fields=plant.weight_fields,
        plant=plant.plant,
        kind="reduced",
    )
    with pytest.raises(DesignError, match="not stabilisable"):
        design_lqr((1650.0, 25.0), 3.0, model=no_input)


def test_gain_bounds_come_from_param_fields() -> None:
    lo, hi = BOUNDS["k_phidot"]
    with pytest.raises(DesignError, match=f"k_phidot = {hi + 1:g} is outside"):
        validate_gains((0.0, 0.0, 50.0, hi + 1.0))
    lo, _ = BOUNDS["k_phi"]
    with pytest.raises(DesignError, match="k_phi = -1 is outside"):
        validate_gains((0.0, 0.0, lo - 1.0, 4.0))


# --- 4 states (issue 9) -------------------------------------------------------------------


def closed_loop_response(gains, x0, seconds: float):
    """The full model under u = -K x from x0, sampled every ms: (t, states x 4)."""
    model = full_model()
    closed = control.ss(model.A - model.B @ np.array([gains]), model.B, np.eye(4), 0.0)
    t = np.linspace(0.0, seconds, round(seconds * 1000) + 1)
    return t, np.asarray(control.initial_response(closed, T=t, X0=x0).outputs)


def settled_from_s(t: np.ndarray, signal: np.ndarray, band: float) -> float:
    """First time after which |signal| stays inside the band for good."""
    outside = np.flatnonzero(np.abs(signal) > band)
    return float(t[outside[-1] + 1]) if outside.size else 0.0


RELEASE = [0.0, 0.0, math.radians(5.0), 0.0]
PUSH = [0.0, 0.0, 0.0, 1.0]  # an instant 1 rad/s, as the simulated robot's push


@pytest.mark.parametrize("weights", [POSITION_HOLD_WEIGHTS, CART_STIFF_WEIGHTS])
def test_four_state_design_stabilises_the_full_model(weights: tuple[float, ...]) -> None:
    design = design_lqr(weights, 3.0)
    assert len(design.K) == 4
    assert design.states == ("x_m", "x_dot_m_s", "phi_rad", "phi_dot_rad_s")
    model = full_model()
    poles = np.linalg.eigvals(model.A - model.B @ np.array([design.K]))
    assert np.all(poles.real < -0.1)
    np.testing.assert_allclose(sorted(poles.real), sorted(p.real for p in design.poles), rtol=1e-9)
    # With u = -K x, a robot ahead of its start (x > 0) must be driven back: k_x < 0
    # (drive forward first so the body tilts back toward -x, then follow it).
    assert design.K[0] < 0.0
    for name, value in design.gains.items():
        lo, hi = BOUNDS[name]
        assert lo <= value <= hi
    for x0 in (RELEASE, PUSH):
        t, x = closed_loop_response(design.K, x0, 60.0)
        assert settled_from_s(t, x[0], 0.05) < 30.0  # back within 5 cm of the start
        assert np.all(np.abs(x[:, -1]) < 1e-3)  # and it stays: no drift over 60 s
        u = -(np.array([design.K]) @ x)[0]
        assert np.max(np.abs(u)) < 10.0  # inside the default u_max: the linear model holds


def test_default_position_hold_recovers_as_fast_as_the_paper() -> None:
    # Issue 9: push recovery (|phi| < 1 deg for good) no slower than the 2-state design
    # by more than 50 %. A stiff loop (1000, 100) brings x back 14x sooner but recovers 4x slower.
    paper = design_lqr((1650.0, 25.0), 3.0)
    t, x = closed_loop_response((0.0, 0.0, *paper.K), PUSH, 14.0)
    paper_recovery_s = settled_from_s(t, x[2], math.radians(1.0))
    assert paper_recovery_s == pytest.approx(0.18, abs=0.01)
    assert abs(x[0, -1]) > 5.0  # and the paper's robot has drifted metres away

    gentle = design_lqr(POSITION_HOLD_WEIGHTS, 3.0)
    t, x = closed_loop_response(gentle.K, PUSH, 60.0)
    assert settled_from_s(t, x[2], math.radians(1.0)) <= 1.5 * paper_recovery_s
    assert np.max(np.abs(x[2][t > 0.3])) < math.radians(0.75)
    assert settled_from_s(t, x[0], 0.05) == pytest.approx(14.2, abs=0.2)

    stiff = design_lqr(CART_STIFF_WEIGHTS, 3.0)
    t, x = closed_loop_response(stiff.K, PUSH, 10.0)
    assert settled_from_s(t, x[2], math.radians(1.0)) > 3.0 * paper_recovery_s
    assert settled_from_s(t, x[0], 0.05) < 1.1
    assert np.max(np.abs(x[0])) < 0.11


def test_four_state_friction_changes_the_design() -> None:
    weights = CART_STIFF_WEIGHTS
    smooth = design_lqr(weights, 3.0, model=full_model(replace(PAPER_PLANT, b=0.0)))
    rough = design_lqr(weights, 3.0, model=full_model(replace(PAPER_PLANT, b=2.0)))
    assert rough.K[1] != pytest.approx(smooth.K[1], rel=1e-3)
    # Position weight only: k_x = -sqrt(q_x / r) whatever the friction (x is a pure integrator
    # of x_dot, and u drives x through the same channel).
    assert smooth.K[0] == pytest.approx(-math.sqrt(weights[0] / 3.0), rel=1e-9)
    assert rough.K[0] == pytest.approx(-math.sqrt(weights[0] / 3.0), rel=1e-9)


def test_four_state_without_position_weights_is_refused() -> None:
    with pytest.raises(DesignError, match="q_x = 0 leaves the position x uncontrolled"):
        design_lqr((0.0, 0.0, 1650.0, 25.0), 3.0)


def test_four_state_without_friction_and_position_weights_is_the_paper_law() -> None:
    # What design_lqr refuses above, computed directly: with b = 0 the phi subsystem of
    # eq. (15) is the reduced model, so the LQR with q_x = q_xdot = 0 returns the paper's
    # gains and leaves a double pole at 0 (x and x_dot are not controlled: constant drift).
    model = full_model(replace(PAPER_PLANT, b=0.0))
    k, _, poles = control.lqr(model.A, model.B, np.diag([0.0, 0.0, 1650.0, 25.0]), 3.0)
    paper = design_lqr((1650.0, 25.0), 3.0)
    np.testing.assert_allclose(k[0], [0.0, 0.0, *paper.K], atol=1e-9)
    poles = np.sort_complex(poles)
    np.testing.assert_allclose(poles[2:].real, [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(poles[:2].real, sorted(p.real for p in paper.poles), rtol=1e-9)


def test_with_friction_the_paper_law_runs_away_slowly() -> None:
    # Friction couples x_dot into phi_ddot (-m l b / den): the paper's law on the full
    # model has a slowly unstable velocity mode (+0.040 1/s at b = 0.1 N s/m). The
    # q_x = q_xdot = 0 LQR stabilises it with k_xdot = -2 b (mirrored to about -0.041)
    # and retunes the phi gains slightly; the position pole stays at 0.
    model = full_model()
    paper = design_lqr((1650.0, 25.0), 3.0)
    law = np.array([[0.0, 0.0, *paper.K]])
    runaway = float(np.max(np.linalg.eigvals(model.A - model.B @ law).real))
    assert runaway == pytest.approx(0.0404, abs=1e-4)
    with pytest.raises(DesignError, match=r"pole 0\.0403"):
        validate_gains((0.0, 0.0, *paper.K), model=model)

    k, _, poles = control.lqr(model.A, model.B, np.diag([0.0, 0.0, 1650.0, 25.0]), 3.0)
    assert k[0][1] == pytest.approx(-2.0 * PAPER_PLANT.b, rel=1e-6)
    assert k[0][2:] == pytest.approx([29.8623, 4.1501], abs=1e-4)
    real = np.sort(poles.real)
    assert real[2] == pytest.approx(-0.0406, abs=1e-4)
    assert real[3] == pytest.approx(0.0, abs=1e-9)


# --- validate_gains -----------------------------------------------------------------------


def test_validate_paper_gains_in_balance_mode() -> None:
    checked = validate_gains((0.0, 0.0, 29.6942, 4.1158))
    assert checked.mode == "balance"
    assert checked.model.kind == "reduced"
    assert checked.stable
    assert max(p.real for p in checked.poles) < -8.0


def test_validate_position_hold_gains() -> None:
    design = design_lqr(POSITION_HOLD_WEIGHTS, 3.0)
    checked = validate_gains(design.K)
    assert checked.mode == "position_hold"
    assert checked.settling_time_s == pytest.approx(design.settling_time_s, rel=1e-9)


@pytest.mark.parametrize(
    ("k", "message"),
    [
        ((0.0, 0.0, math.nan, 4.0), "k_phi = nan is not finite"),
        ((0.0, 0.0, 29.0), "K needs 4 gains"),
        ((0.0, 0.0, 3.0, 4.0), "not asymptotically stable"),  # k_phi < m g l (M+m) / (m l): falls
        ((0.0, 0.0, 29.6942, 0.0), "not asymptotically stable"),  # no damping: oscillates
        ((5.0, 0.0, 29.6942, 4.1158), "not asymptotically stable"),  # position gain of wrong sign
    ],
)
def test_validate_gains_refuses(k: tuple[float, ...], message: str) -> None:
    with pytest.raises(DesignError, match=message):
        validate_gains(k)


def test_validate_gains_reduced_model_has_no_position() -> None:
    with pytest.raises(DesignError, match="need the 4-state model"):
        validate_gains((-1.0, -1.0, 40.0, 6.0), model=reduced_model())


def test_validate_gains_checks_the_sampled_loop() -> None:
    stiff = (0.0, 0.0, 200.0, 30.0)
    assert validate_gains(stiff).stable
    assert validate_gains(stiff, rate_hz=500.0).stable
    # At 100 Hz the fast pole (-200 rad/s continuous) leaves the unit circle.
    with pytest.raises(DesignError, match="not asymptotically stable"):
        validate_gains(stiff, rate_hz=100.0)
