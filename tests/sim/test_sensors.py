"""The virtual MPU6050: noise at datasheet densities, bias, and the plant's physics on the bus."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest
import serial

from groundstation.sim import SimConfig, SimulatedRobot, TruthSample

from .conftest import ImuLine, imu_lines, read_lines

pytestmark = pytest.mark.sim

PROBE = "firmware/sim/build/tests/twi_probe.elf"
ACC_LSB_PER_G = 16384.0
GYRO_LSB_PER_DPS = 131.0
# MPU-6050 datasheet: accelerometer 400 ug/sqrt(Hz), gyro 0.005 deg/s/sqrt(Hz);
# DLPF_CFG = 3 (the probe's and the firmware's CONFIG): 44 Hz / 42 Hz bandwidth.
# A first-order low-pass passes white noise over pi/2 * f_c (its noise bandwidth).
SIGMA_ACC = 400e-6 * ACC_LSB_PER_G * math.sqrt(math.pi / 2 * 44)
SIGMA_GYRO = 0.005 * GYRO_LSB_PER_DPS * math.sqrt(math.pi / 2 * 42)

M, m, lc, g, ic = 0.285, 0.285, 0.0565, 9.8, 0.003639165


def _record(cfg: SimConfig, until_t_s: float) -> tuple[list[ImuLine], dict[str, Any]]:
    with SimulatedRobot(PROBE, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        lines = read_lines(port, wall_s=20.0, until_t_s=until_t_s)
        port.close()
        return imu_lines(lines), robot.ready


def _detrended_std(v: np.ndarray) -> float:
    t = np.arange(len(v))
    return float(np.std(v - np.polyval(np.polyfit(t, v, 1), t)))


def test_noise_levels_match_the_datasheet_densities() -> None:
    samples, ready = _record(SimConfig(tilt_deg=0.0, seed=11), 2.5)
    held = [s for s in samples if s.t_s > 0.1]
    assert len(held) > 1000
    a = np.array([[s.ax, s.ay, s.az, s.gx, s.gy, s.gz] for s in held], dtype=float)
    for col in range(3):
        assert _detrended_std(a[:, col]) == pytest.approx(SIGMA_ACC, rel=0.12)
    for col in range(3, 6):
        assert _detrended_std(a[:, col]) == pytest.approx(SIGMA_GYRO, rel=0.12)
    # the harness's own figure (exact discrete filter) agrees with the datasheet formula
    assert float(ready["sigma_accel_lsb"]) == pytest.approx(SIGMA_ACC, rel=0.02)
    assert float(ready["sigma_gyro_lsb"]) == pytest.approx(SIGMA_GYRO, rel=0.02)
    # upright at rest: 1 g on Z, nothing on X/Y; gyro = its biases (0.8, 1.5, -0.4 deg/s)
    mean = a.mean(axis=0)
    assert mean[0] == pytest.approx(0.0, abs=8)
    assert mean[1] == pytest.approx(0.0, abs=8)
    assert mean[2] == pytest.approx(ACC_LSB_PER_G, abs=8)
    assert mean[3:] == pytest.approx(np.array([0.8, 1.5, -0.4]) * GYRO_LSB_PER_DPS, abs=3)


def test_noise_follows_the_configured_density_and_seed() -> None:
    quiet, _ = _record(SimConfig(tilt_deg=0.0, accel_density_ug=100, gyro_density_mdps=1.25), 1.5)
    a = np.array([s.ax for s in quiet if s.t_s > 0.1], dtype=float)
    assert _detrended_std(a) == pytest.approx(SIGMA_ACC / 4, rel=0.15)
    one, _ = _record(SimConfig(tilt_deg=0.0, seed=5), 0.3)
    two, _ = _record(SimConfig(tilt_deg=0.0, seed=5), 0.3)
    other, _ = _record(SimConfig(tilt_deg=0.0, seed=6), 0.3)
    by_t = {s.t_s: s for s in two}
    common = [s for s in one if s.t_s in by_t]
    assert len(common) > 50
    assert all(s == by_t[s.t_s] for s in common)  # same seed, same readings
    other_t = {s.t_s: s for s in other}
    assert sum(s != other_t.get(s.t_s, s) for s in common) > 40


def test_tilt_reads_as_gravity_on_x() -> None:
    samples, _ = _record(SimConfig(tilt_deg=5.0, seed=3), 1.2)
    held = [s for s in samples if s.t_s > 0.1]
    ax = np.mean([s.ax for s in held])
    az = np.mean([s.az for s in held])
    # leaning backward by phi: ax = +g sin(phi), az = g cos(phi) (hardware contract)
    assert ax == pytest.approx(ACC_LSB_PER_G * math.sin(math.radians(5)), abs=8)
    assert az == pytest.approx(ACC_LSB_PER_G * math.cos(math.radians(5)), abs=8)
    assert math.degrees(math.atan2(ax, az)) == pytest.approx(5.0, abs=0.05)


def _phi_ddot(s: TruthSample) -> float:
    """phi'' from eq. (6) with theta = pi + phi: (I + m l^2) phi'' = m g l sin + m l cos x''."""
    return (m * g * lc * math.sin(s.phi_rad) + m * lc * math.cos(s.phi_rad) * s.x_ddot_mps2) / (
        ic + m * lc**2
    )


def _acc_angle_deg(s: TruthSample, h: float = 0.08) -> float:
    """Specific force at the chip, h above the axle, in chip axes (an independent derivation)."""
    p, w, pdd = s.phi_rad, s.phi_dot_rps, _phi_ddot(s)
    fx = s.x_ddot_mps2 - h * (pdd * math.cos(p) - w * w * math.sin(p))
    fz = g - h * (pdd * math.sin(p) + w * w * math.cos(p))
    ax = fx * math.cos(p) + fz * math.sin(p)
    az = -fx * math.sin(p) + fz * math.cos(p)
    return math.degrees(math.atan2(ax, az))


def test_cart_acceleration_corrupts_the_accelerometer_angle() -> None:
    # the paper's cart (the ideal force source): full duty is exactly u_max = 10 N, the
    # force the physics above is checked against
    cfg = SimConfig(tilt_deg=0.0, seed=4, motor_model="ideal_force")
    with SimulatedRobot(PROBE, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        read_lines(port, wall_s=10.0, until_t_s=0.2)
        robot.stream_truth(1000.0)
        port.write(b"M 255\n")  # full forward: u = 10 N
        truth: list[TruthSample] = []
        lines: list[str] = []
        deadline = time.monotonic() + 20.0
        for s in robot.truth_samples(1000.0, timeout_s=5.0):
            truth.append(s)
            lines += read_lines(port, wall_s=0.0)
            if (s.u_n and s.t_sim_s > min(x.t_sim_s for x in truth if x.u_n) + 0.08) or (
                time.monotonic() > deadline
            ):
                break
        lines += read_lines(port, wall_s=0.3)
        port.close()
    t_on = min(s.t_sim_s for s in truth if s.u_n)
    by_ms = {round(s.t_sim_s * 1000): s for s in truth}
    measured = [x for x in imu_lines(lines) if t_on + 0.02 <= x.t_s <= t_on + 0.07]
    assert len(measured) > 15
    worst_gap = 0.0
    checked = 0
    for x in measured:
        k = round(x.t_s * 1000)
        if k not in by_ms or k - 4 not in by_ms:
            continue  # the truth stream drops records for a slow client
        s = by_ms[k]
        # the harness's noise-free angle is the physics above
        assert s.acc_angle_deg == pytest.approx(_acc_angle_deg(s), abs=0.05)
        # what the firmware reads: that angle through the DLPF (3.6 ms) and noise
        lag = by_ms[k - 4]
        assert x.acc_angle_deg == pytest.approx(lag.acc_angle_deg, abs=3.0)
        worst_gap = max(worst_gap, x.acc_angle_deg - math.degrees(s.phi_rad))
        checked += 1
    assert checked > 10
    # ~2 g of cart acceleration: the accelerometer "angle" is off by tens of degrees
    assert worst_gap > 40.0


def test_gyro_measures_the_pitch_rate() -> None:
    cfg = SimConfig(hold=False, tilt_deg=1.0, seed=9, gyro_bias_dps=1.5, bias_rw_dps=0.0)
    with SimulatedRobot(PROBE, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        truth = []
        lines: list[str] = []
        for s in robot.truth_samples(1000.0, timeout_s=5.0):
            truth.append(s)
            lines += read_lines(port, wall_s=0.0)
            if s.t_sim_s > 0.42:
                break
        lines += read_lines(port, wall_s=0.3)
        port.close()
    by_ms = {round(s.t_sim_s * 1000): s for s in truth}
    checked = 0
    for x in imu_lines(lines):
        k = round(x.t_s * 1000)
        if 0.25 <= x.t_s <= 0.4 and k - 4 in by_ms:
            rate_dps = -(x.gy - 1.5 * GYRO_LSB_PER_DPS) / GYRO_LSB_PER_DPS  # contract: -gy/131
            expect = math.degrees(by_ms[k - 4].phi_dot_rps)
            assert rate_dps == pytest.approx(expect, rel=0.08, abs=0.2)
            checked += 1
    assert checked > 30
