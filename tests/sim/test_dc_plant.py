"""The wheeled robot's physics in C (``wip.c``, ``drive.c``), through ctypes, against closed forms.

Every expected value here is computed in Python from the equations (the contract's
linearisation, the motor's steady state), never read back from the C code.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from tests.sim import simphys as sp
from tests.sim.simphys import DRIVE_BRAKE, DRIVE_COAST, DRIVE_ON

pytestmark = pytest.mark.sim

# groundstation/robots/paper.toml
M_BASE, M_BODY, L_COM, I_BODY, G_ACC = 0.285, 0.285, 0.0565, 0.003639165, 9.8
R_W, J_W, J_R, GEAR = 0.0325, 3.2e-5, 5.0e-7, 34.0
R_A, K_T, ETA, T_C, B_V = 4.0, 0.0107, 0.75, 0.0018, 3.1e-7
DROP, DROP_PER_A, V_B, R_INT = 1.8, 1.4, 11.1, 0.15
DT = 1e-3


def _constants(j_w: float = J_W, j_r: float = J_R) -> tuple[float, float, float]:
    a = M_BASE + M_BODY + (j_w + 2 * GEAR**2 * j_r) / R_W**2
    c = M_BODY * L_COM - 2 * GEAR * (GEAR - 1) * j_r / R_W
    d = I_BODY + M_BODY * L_COM**2 + 2 * (GEAR - 1) ** 2 * j_r
    return a, c, d


def _params(**changes: float) -> sp.WipParams:
    p = sp.lib().wip_default_params()
    for name, value in changes.items():
        if name in ("b_nspm", "M_kg", "m_kg"):
            setattr(p.body, name, value)
        elif name in ("r_m", "j_w_kgm2", "j_r_kgm2"):
            setattr(p, name, value)
        else:
            setattr(p.drive, name, value)
    return p


def test_defaults_are_the_robot_files() -> None:
    p = sp.lib().wip_default_params()
    assert (p.body.M_kg, p.body.m_kg, p.body.l_m, p.body.I_kgm2) == (M_BASE, M_BODY, L_COM, I_BODY)
    assert (p.r_m, p.j_w_kgm2, p.j_r_kgm2, p.body.b_nspm) == (R_W, J_W, J_R, 0.1)
    d = p.drive
    assert (d.r_a_ohm, d.k_t_nm_per_a, d.gear_ratio, d.gear_eff) == (R_A, K_T, GEAR, ETA)
    assert (d.coulomb_nm, d.viscous_nms, d.drop_v, d.drop_v_per_a) == (T_C, B_V, DROP, DROP_PER_A)
    assert (d.batt_v, d.batt_r_ohm) == (V_B, R_INT)


def test_the_contracts_numbers() -> None:
    a, c, d = _constants()
    assert a == pytest.approx(1.6947, abs=5e-5)  # the contract writes 1.694
    assert c == pytest.approx(-0.0184, abs=5e-5)
    a21 = M_BODY * G_ACC * L_COM / (d - c**2 / a)
    b2 = (R_W + c / a) / (d - c**2 / a)
    assert a21 == pytest.approx(29.0, abs=0.05)
    assert b2 == pytest.approx(3.98, abs=0.005)
    # massless wheels and rotors: the motors' reaction alone more than doubles the cart's B2
    a0, c0, d0 = _constants(0.0, 0.0)
    assert (R_W + c0 / a0) / (d0 - c0**2 / a0) == pytest.approx(14.84, abs=0.005)


@pytest.mark.parametrize(("j_w", "j_r"), [(J_W, J_R), (0.0, 0.0), (1e-4, 2e-6)])
def test_linearisation_at_upright_matches_the_linear_model(j_w: float, j_r: float) -> None:
    p = _params(j_w_kgm2=j_w, j_r_kgm2=j_r)
    a, c, d = _constants(j_w, j_r)
    b = 0.1
    # [[a, -c], [-c, d]] [x'', phi''] = [u - b x', m g l phi + u r]
    minv = np.linalg.inv(np.array([[a, -c], [-c, d]]))
    expected = {
        "u": minv @ np.array([1.0, R_W]),
        "phi": minv @ np.array([0.0, M_BODY * G_ACC * L_COM]),
        "x_dot": minv @ np.array([-b, 0.0]),
    }
    h = 1e-7
    x0, p0 = sp.wip_accel(p, sp.state(), 0.0)
    assert (x0, p0) == (0.0, 0.0)  # upright at rest is an equilibrium
    got = {
        "u": sp.wip_accel(p, sp.state(), h * R_W),  # u = tau / r
        "phi": sp.wip_accel(p, sp.state(phi_rad=h), 0.0),
        "x_dot": sp.wip_accel(p, sp.state(x_dot_mps=h), 0.0),
    }
    for name, (xdd, pdd) in got.items():
        assert xdd / h == pytest.approx(expected[name][0], rel=1e-6), name
        assert pdd / h == pytest.approx(expected[name][1], rel=1e-6), name
    # phi_dot enters only squared: no linear term
    xdd, pdd = sp.wip_accel(p, sp.state(phi_dot_rps=h), 0.0)
    assert abs(xdd) < 1e-12
    assert abs(pdd) < 1e-12


def test_the_cart_is_the_papers_model() -> None:
    """The ideal_force plant (plant.c) is still eq. (19): B2 = 6.9002 for a force on the cart."""
    p = sp.lib().plant_default_params()
    _, pdd = _cart_accel(p, 1e-6)
    assert pdd / 1e-6 == pytest.approx(6.9002, abs=5e-4)


def _cart_accel(p: sp.PlantParams, force_n: float) -> tuple[float, float]:
    import ctypes

    xdd, pdd = ctypes.c_double(), ctypes.c_double()
    s = sp.state()
    sp.lib().plant_accel(
        ctypes.byref(p), ctypes.byref(s), force_n, ctypes.byref(xdd), ctypes.byref(pdd)
    )
    return xdd.value, pdd.value


def _energy(s: sp.PlantState, j_r: float) -> float:
    """T + V of the wheeled robot, written out from the bodies (not the mass matrix)."""
    v, w, phi = s.x_dot_mps, s.phi_dot_rps, s.phi_rad
    body = 0.5 * M_BODY * ((v - L_COM * math.cos(phi) * w) ** 2 + (L_COM * math.sin(phi) * w) ** 2)
    body += 0.5 * I_BODY * w**2
    base = 0.5 * M_BASE * v**2 + 0.5 * J_W * (v / R_W) ** 2
    rotor_rps = GEAR * (v / R_W + w) - w  # absolute: geared to the wheel, carried by the body
    rotors = 2 * 0.5 * j_r * rotor_rps**2
    return body + base + rotors + M_BODY * G_ACC * L_COM * math.cos(phi)


@pytest.mark.parametrize("j_r", [J_R, 5e-6])
def test_energy_and_momentum_hold_without_friction_and_motors(j_r: float) -> None:
    p = _params(b_nspm=0.0, coulomb_nm=0.0, viscous_nms=0.0, j_r_kgm2=j_r)
    w = sp.new_wip(p, sp.state(phi_rad=5 * sp.DEG, x_dot_mps=0.1))
    a, c0, _ = _constants(J_W, j_r)

    def momentum(s: sp.PlantState) -> float:
        c = M_BODY * L_COM * math.cos(s.phi_rad) - (M_BODY * L_COM - c0)
        return a * s.x_dot_mps - c * s.phi_dot_rps

    e0, p0 = _energy(w.s, j_r), momentum(w.s)
    assert e0 == pytest.approx(sp.energy(p, w.s), rel=1e-12)
    assert p0 == pytest.approx(sp.momentum(p, w.s), rel=1e-12)
    steps = 0
    while w.s.phi_rad < 70 * sp.DEG:
        sp.step(w, DT)
        steps += 1
        assert _energy(w.s, j_r) == pytest.approx(e0, rel=1e-9)
        assert momentum(w.s) == pytest.approx(p0, abs=1e-10)
        assert not w.fallen
        assert steps < 5000
    assert sp.wheel_rel_rps(w) != 0.0  # the wheels turned freely under the falling body


def test_friction_takes_energy_out() -> None:
    p = _params(coulomb_nm=0.0)  # b and the viscous friction only
    w = sp.new_wip(p, sp.state(phi_rad=5 * sp.DEG, x_dot_mps=0.3))
    last = _energy(w.s, J_R)
    for _ in range(300):
        sp.step(w, DT)
        now = _energy(w.s, J_R)
        assert now < last
        last = now


def _steady_drive(duty: float, w_rel_rps: float, r_int: float = R_INT) -> tuple[float, float]:
    """(i, V_t) of both wheels driven at ``duty`` (region |i| <= 1 A or above), solved here."""

    def residual(i: float) -> float:
        v_t = V_B - r_int * 2 * duty * i
        drop = DROP + DROP_PER_A * max(0.0, abs(i) - 1.0)
        return R_A * i + K_T * GEAR * w_rel_rps - duty * (v_t - drop)

    i = brentq(residual, -10.0, 10.0, xtol=1e-15)
    return i, V_B - r_int * 2 * duty * i


def test_stall_current_is_v_over_r_at_zero_speed() -> None:
    # an ideal source and bridge: exactly V / R
    p = _params(batt_r_ohm=0.0, drop_v=0.0, drop_v_per_a=0.0).drive
    out = sp.drive_solve(p, (DRIVE_ON, DRIVE_ON), (1.0, 1.0), 0.0)
    assert out.i_a[0] == pytest.approx(V_B / R_A, rel=1e-12)
    assert out.i_a[1] == pytest.approx(V_B / R_A, rel=1e-12)
    assert out.v_term_v == V_B
    # the real bridge and battery: the drop grows above 1 A, the terminal voltage sags
    p = sp.lib().drive_default_params()
    out = sp.drive_solve(p, (DRIVE_ON, DRIVE_ON), (1.0, 1.0), 0.0)
    i, v_t = _steady_drive(1.0, 0.0)
    assert i > 1.0  # in the growing-drop region
    assert out.i_a[0] == pytest.approx(i, rel=1e-9)
    assert out.v_term_v == pytest.approx(v_t, rel=1e-9)
    assert out.v_term_v == pytest.approx(V_B - R_INT * 2 * i, rel=1e-9)
    assert out.i_batt_a == pytest.approx(2 * i, rel=1e-9)
    # the torque at each wheel: eta G k_t i (no speed, no viscous friction)
    assert out.tau_wheel_nm[0] == pytest.approx(ETA * GEAR * K_T * i, rel=1e-9)


def test_the_battery_sags_with_the_total_current() -> None:
    p = sp.lib().drive_default_params()
    one = sp.drive_solve(p, (DRIVE_ON, DRIVE_COAST), (1.0, 0.0), 0.0)
    both = sp.drive_solve(p, (DRIVE_ON, DRIVE_ON), (1.0, 1.0), 0.0)
    assert one.i_a[1] == 0.0
    assert V_B - one.v_term_v == pytest.approx(R_INT * one.i_a[0], rel=1e-9)
    assert V_B - both.v_term_v == pytest.approx(R_INT * 2 * both.i_a[0], rel=1e-9)
    assert both.v_term_v < one.v_term_v < V_B
    # at half duty the bridge draws half the motor current from the battery
    half = sp.drive_solve(p, (DRIVE_ON, DRIVE_ON), (0.5, 0.5), 0.0)
    assert half.i_batt_a == pytest.approx(half.i_a[0], rel=1e-9)
    i, v_t = _steady_drive(0.5, 0.0)
    assert half.i_a[0] == pytest.approx(i, rel=1e-9)
    assert half.v_term_v == pytest.approx(v_t, rel=1e-9)


def test_back_emf_and_brake() -> None:
    p = sp.lib().drive_default_params()
    w_rel = 10.0
    out = sp.drive_solve(p, (DRIVE_ON, DRIVE_ON), (-0.6, -0.6), w_rel)
    i, _ = _steady_drive(-0.6, w_rel)
    assert out.i_a[0] == pytest.approx(i, rel=1e-9)
    assert out.tau_wheel_nm[0] == pytest.approx(
        ETA * GEAR * (K_T * i - B_V * GEAR * w_rel), rel=1e-9
    )
    brake = sp.drive_solve(p, (DRIVE_BRAKE, DRIVE_COAST), (0.5, 0.0), w_rel)
    assert brake.i_a[0] == pytest.approx(-0.5 * K_T * GEAR * w_rel / R_A, rel=1e-12)
    assert brake.i_a[1] == 0.0
    assert brake.v_term_v == V_B  # a shorted motor draws nothing from the battery


def _no_load_wheel_rps(duty: float) -> float:
    """Lifted wheel, steady: k_t i = T_c + b_v G w at the shaft (no load), solved here."""

    def residual(w: float) -> float:
        i, _ = _steady_drive(duty, w)
        return K_T * i - T_C - B_V * GEAR * w

    return float(brentq(residual, 0.0, 100.0, xtol=1e-13))


def test_no_load_speed_of_a_lifted_wheel() -> None:
    w = sp.new_wip(sp.lib().wip_default_params(), sp.state())
    sp.lift(w, True)
    sp.set_inputs(w, (DRIVE_ON, DRIVE_ON), (1.0, 1.0))
    sp.step(w, DT, 1000)
    expected = _no_load_wheel_rps(1.0)
    assert sp.wheel_rel_rps(w) == pytest.approx(expected, rel=1e-6)
    # the 25GA370's ~300 rpm at 12 V, less the L298's drop
    assert expected * 60 / (2 * math.pi) == pytest.approx(223, abs=2)
    assert w.s.x_m == 0.0
    assert w.s.phi_rad == 0.0  # the hand holds the body
    assert w.lift_rad > 0.0


def test_a_duty_below_the_coulomb_friction_does_not_turn_a_lifted_wheel() -> None:
    # the duty whose stall torque equals the friction: k_t d (V_t - drop) / R = T_c
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        i, _ = _steady_drive(mid, 0.0)
        lo, hi = (mid, hi) if K_T * i < T_C else (lo, mid)
    breakaway = lo
    assert breakaway == pytest.approx(0.0724, abs=5e-4)
    for duty, turns in ((0.97 * breakaway, False), (1.03 * breakaway, True)):
        w = sp.new_wip(sp.lib().wip_default_params(), sp.state())
        sp.lift(w, True)
        sp.set_inputs(w, (DRIVE_ON, DRIVE_ON), (duty, duty))
        sp.step(w, DT, 500)
        assert (w.lift_rad > 0.0) is turns, duty
        assert bool(w.stuck) is not turns
    # and once the duty drops back below it, the wheel stops and stays stopped
    sp.set_inputs(w, (DRIVE_ON, DRIVE_ON), (0.5 * breakaway, 0.5 * breakaway))
    sp.step(w, DT, 500)
    assert sp.wheel_rel_rps(w) == 0.0
    assert w.stuck
    stopped_at = w.lift_rad
    sp.step(w, DT, 500)
    assert w.lift_rad == stopped_at


def test_motors_off_the_friction_holds_the_wheels_and_the_robot_tips_as_one_body() -> None:
    phi0 = 1 * sp.DEG
    w = sp.new_wip(sp.lib().wip_default_params(), sp.state(phi_rad=phi0))
    wheel0 = w.s.x_m / R_W + w.s.phi_rad
    # locked, x' = -r phi': one rigid body rolling, T = 1/2 (a r^2 + 2 c r + d) phi'^2,
    # so phi = phi0 cosh(rate t) while small
    a, c, d = _constants()
    rate = math.sqrt(M_BODY * G_ACC * L_COM / (a * R_W**2 + 2 * c * R_W + d))
    for k in range(1, 401):
        sp.step(w, DT)
        assert w.s.x_m / R_W + w.s.phi_rad == pytest.approx(wheel0, abs=1e-12)
        if k == 150:
            assert w.s.phi_rad == pytest.approx(phi0 * math.cosh(rate * k * DT), rel=2e-3)
    assert w.stuck
    assert w.s.phi_rad > 3 * phi0  # it still falls, rolling backward with the body
    assert w.s.x_m < 0.0
    # the lock's torque stayed within both motors' Coulomb friction at the wheels
    assert abs(w.tau_nm) <= 2 * ETA * GEAR * T_C
    # without the friction the wheels turn relative to the falling body
    free = sp.new_wip(_params(coulomb_nm=0.0), sp.state(phi_rad=phi0))
    sp.step(free, DT, 400)
    assert free.s.x_m / R_W + free.s.phi_rad != pytest.approx(wheel0, abs=1e-3)


def test_driving_forward_leans_the_body_back_and_rolls_forward() -> None:
    w = sp.new_wip(sp.lib().wip_default_params(), sp.state())
    sp.set_inputs(w, (DRIVE_ON, DRIVE_ON), (0.5, 0.5))
    assert w.phi_ddot_rps2 > 0.0
    assert w.x_ddot_mps2 > 0.0
    sp.step(w, DT, 100)
    assert w.s.phi_rad > 0.0
    assert w.s.x_dot_mps > 0.0
    # one wheel alone: half the torque (the planar model sums both wheels)
    one = sp.new_wip(sp.lib().wip_default_params(), sp.state())
    sp.set_inputs(one, (DRIVE_ON, DRIVE_COAST), (0.5, 0.0))
    both_motor = w.out.tau_wheel_nm[0]
    assert one.out.i_a[1] == 0.0
    assert one.out.tau_wheel_nm[0] > 0.0
    assert both_motor > 0.0


def test_a_strong_drive_reverses_the_wheels_without_a_stop() -> None:
    """Through zero under full reverse duty the friction cannot hold: no lock, no lost step."""
    w = sp.new_wip(sp.lib().wip_default_params(), sp.state())
    sp.lift(w, True)
    sp.set_inputs(w, (DRIVE_ON, DRIVE_ON), (1.0, 1.0))
    sp.step(w, DT, 300)
    sp.set_inputs(w, (DRIVE_ON, DRIVE_ON), (-1.0, -1.0))
    speeds = [sp.wheel_rel_rps(w)]
    for _ in range(300):
        sp.step(w, DT)
        assert not w.stuck
        speeds.append(sp.wheel_rel_rps(w))
    assert speeds[0] > 20.0
    assert all(b < a for a, b in itertools.pairwise(speeds[:150]))  # strictly down through zero
    assert 0.0 not in speeds
    assert speeds[-1] == pytest.approx(-_no_load_wheel_rps(1.0), rel=1e-3)
