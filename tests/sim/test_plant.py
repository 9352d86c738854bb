"""The ideal-force plant: paper eq. (3), (6) with Table 1, against closed forms and invariants.

Every config names ``motor_model="ideal_force"``: these are the paper's cart-pendulum pushed
by an exact force, whatever the simulator's default (the wheeled robot on DC motors is
``test_dc_plant.py`` and ``test_dc_harness.py``).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import serial
from scipy.linalg import expm

from groundstation.sim import SimConfig, SimulatedRobot, TruthSample

pytestmark = pytest.mark.sim

# Table 1 of the paper; I about the body's centre of mass.
# lc: axle to the body's centre of mass; ic: body inertia about that centre.
M, m, lc, g, ic = 0.285, 0.285, 0.0565, 9.8, 0.003639165
Q = ic * (M + m) + M * m * lc**2
A21 = m * g * lc * (M + m) / Q  # 38.5447 in eq. (19)
B2 = m * lc / Q  # 6.9002


def _collect(robot: SimulatedRobot, rate_hz: float, until_t_s: float) -> list[TruthSample]:
    out = []
    deadline = time.monotonic() + 30.0
    for sample in robot.truth_samples(rate_hz, timeout_s=5.0):
        out.append(sample)
        if sample.t_sim_s >= until_t_s or time.monotonic() > deadline:
            break
    robot.stream_truth(0)
    return out


def _linear_4state(b: float) -> np.ndarray:
    """Eq. (15) (with its B2 erratum and I + m l^2 fixed), state [x, x_dot, phi, phi_dot]."""
    return np.array(
        [
            [0, 1, 0, 0],
            [0, -(ic + m * lc**2) * b / Q, m**2 * g * lc**2 / Q, 0],
            [0, 0, 0, 1],
            [0, -m * lc * b / Q, A21, 0],
        ]
    )


def test_table1_gives_the_papers_model() -> None:
    assert pytest.approx(38.5447, abs=5e-4) == A21
    assert pytest.approx(6.9002, abs=5e-4) == B2


def test_free_fall_from_small_tilt_follows_the_linearisation() -> None:
    tilt_deg = 1.0
    cfg = SimConfig(motor_model="ideal_force", hold=False, tilt_deg=tilt_deg, friction_nspm=0.1)
    with SimulatedRobot("firmware/sim/build/tests/twi_probe.elf", config=cfg, fast=True) as robot:
        samples = _collect(robot, 1000.0, 0.45)
    assert len(samples) > 200
    a = _linear_4state(0.1)
    x0 = np.array([0.0, 0.0, math.radians(tilt_deg), 0.0])
    worst = 0.0
    for s in samples:
        lin = expm(a * s.t_sim_s) @ x0
        worst = max(worst, abs(s.phi_rad - lin[2]) / lin[2])
        assert s.x_m == pytest.approx(lin[0], rel=0.03, abs=2e-6)
    assert worst < 0.01  # phi reaches ~8 deg: sin(phi)/phi > 0.996
    last = samples[-1]
    # the growth rate is the paper's sqrt(A21) (eq. 19): phi_dot / phi -> sqrt(A21) tanh(...)
    rate = last.phi_dot_rps / last.phi_rad
    root = math.sqrt(A21)
    assert rate == pytest.approx(root * math.tanh(root * last.t_sim_s), rel=0.01)


def _energy(s: TruthSample) -> float:
    c = math.cos(s.phi_rad)
    v, w = s.x_dot_mps, s.phi_dot_rps
    kinetic = (
        0.5 * M * v**2 + 0.5 * m * (v**2 - 2 * lc * c * v * w + (lc * w) ** 2) + 0.5 * ic * w**2
    )
    return kinetic + m * g * lc * c


def _momentum(s: TruthSample) -> float:
    return (M + m) * s.x_dot_mps - m * lc * math.cos(s.phi_rad) * s.phi_dot_rps


def test_energy_and_momentum_are_conserved_without_friction() -> None:
    cfg = SimConfig(motor_model="ideal_force", hold=False, tilt_deg=5.0, friction_nspm=0.0)
    with SimulatedRobot("firmware/sim/build/tests/twi_probe.elf", config=cfg, fast=True) as robot:
        samples = _collect(robot, 500.0, 1.0)
    falling = [s for s in samples if not s.fallen and abs(s.phi_rad) < math.radians(79)]
    assert len(falling) > 100
    assert math.degrees(falling[-1].phi_rad) > 45  # well into the nonlinear range
    e0 = _energy(falling[0])
    for s in falling:
        assert _energy(s) == pytest.approx(e0, rel=2e-5)
        assert _momentum(s) == pytest.approx(0.0, abs=2e-5)
    # the cart moves opposite to the body's centre of mass
    assert falling[-1].x_m > 0.0
    assert any(s.fallen for s in samples)


def test_push_changes_phi_dot_by_the_impulse() -> None:
    cfg = SimConfig(motor_model="ideal_force", hold=False, tilt_deg=0.0)
    with SimulatedRobot("firmware/sim/build/tests/twi_probe.elf", config=cfg, fast=True) as robot:
        reply = robot.request("push 1.0")
        # upright at rest (an equilibrium): phi_dot is exactly the impulse
        assert reply["phi_dot"] == pytest.approx(1.0, abs=1e-9)
        stream = robot.truth_samples(1000.0, timeout_s=5.0)
        after = next(s for s in stream if s.t_sim_s > reply["t"])
        assert after.phi_dot_rps == pytest.approx(1.0, rel=0.05)
        before = after.phi_dot_rps
        assert robot.push(-0.5) == pytest.approx(before - 0.5, abs=0.05)


def test_held_until_the_motors_drive_then_force_follows_the_duty() -> None:
    cfg = SimConfig(motor_model="ideal_force", hold=True, tilt_deg=5.0)
    with SimulatedRobot("firmware/sim/build/tests/twi_probe.elf", config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        held = _collect(robot, 200.0, 0.3)
        assert all(s.held and s.phi_rad == pytest.approx(math.radians(5.0)) for s in held)
        assert all(s.u_n == 0.0 for s in held)
        port.write(b"M 100\n")  # forward at duty 100 (probe: OCR0A/B + IN1/IN3)
        robot.wait_event("released", timeout_s=10)
        moving = _collect(robot, 200.0, held[-1].t_sim_s + 0.3)
        port.write(b"M -51\n")
        time.sleep(0.2)
        backward = _collect(robot, 200.0, moving[-1].t_sim_s + 0.05)
        port.close()
    driven = [s for s in moving if not s.held]
    assert driven
    # u = sign * duty / 255 * u_max (hardware contract, u_max = 10 N)
    assert driven[-1].u_n == pytest.approx(100 / 255 * 10.0, rel=1e-3)
    assert backward[-1].u_n == pytest.approx(-51 / 255 * 10.0, rel=1e-3)
    # a forward force turns the body backward (phi grows) and moves the cart forward
    assert driven[-1].phi_rad > math.radians(5.0)
    assert driven[-1].x_dot_mps > 0.0
