"""The firmware's compensation of the chip's own acceleration (``firmware/core/accel_comp.c``).

The host-compiled C (through ctypes) with encoder sums and gyro readings as
the firmware passes them: it returns the chip's acceleration (the wheels'
from the encoders' second difference, the tangential one from the gyro's
difference), low-passed, as an angle that the firmware takes off the
accelerometer's angle (``tilt_deg`` below does what ``robot.c`` does). Then the
real firmware ELF in the simulated robot: balancing without pushes, the
accelerometer's angle in TELEMETRY against the true tilt.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import msgspec
import numpy as np
import pytest

from groundstation.design.robot_design import design_for_robot
from groundstation.robot import load_robot
from groundstation.sim import MotorModel, SimConfig
from groundstation.sim._harness import REPO_ROOT
from protocol import messages as msg
from protocol.spec import Mode

from .test_firmware import Run, _start, _stop

SOURCE = REPO_ROOT / "firmware" / "core" / "accel_comp.c"
G, LSB_PER_G, R_M, CPR, DT = 9.80665, 16384.0, 0.0325, 1496.0, 0.002
L_IMU_M = 0.08  # ACCOMP_L_IMU_M
GYRO_LSB_PER_DPS = 131.0
M_PER_COUNT = math.pi * R_M / CPR  # rim travel per count of the sum left + right
UNIT_DEG = 2.0**-12  # the filter's fixed-point unit (ACCOMP_FRAC_BITS)


class AccComp(ctypes.Structure):
    _fields_ = (
        ("sum_prev", ctypes.c_int32),
        ("dsum_prev", ctypes.c_int32),
        ("gy_prev", ctypes.c_int16),
        ("primed", ctypes.c_uint8),
        ("per_d2", ctypes.c_int32),
        ("per_dgy", ctypes.c_int16),
        ("y", ctypes.c_int32 * 4),
    )


@pytest.fixture(scope="module")
def lib(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    out: Path = tmp_path_factory.mktemp("accomp") / "libaccomp.so"
    subprocess.run(
        [
            cc,
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-O1",
            "-shared",
            "-fPIC",
            "-I",
            str(SOURCE.parent),
            "-o",
            str(out),
            str(SOURCE),
        ],
        check=True,
    )
    so = ctypes.CDLL(str(out))
    so.accomp_set_scale.argtypes = [
        ctypes.POINTER(AccComp),
        ctypes.c_float,
        ctypes.c_float,
        ctypes.c_float,
    ]
    so.accomp_reset.argtypes = [ctypes.POINTER(AccComp)]
    so.accomp_step.argtypes = [ctypes.POINTER(AccComp), ctypes.c_int32, ctypes.c_int16]
    so.accomp_step.restype = ctypes.c_float
    return so


def tilt_deg(ax: int, az: int, comp_deg: float) -> float:
    """The accelerometer's tilt as robot.c computes it: atan2 of the raw counts, less the chip's."""
    return math.degrees(math.atan2(ax, az)) - comp_deg


def gyro_lsb(phi_dot_rps: float) -> int:
    """The raw gyro Y for a pitch rate (chip axes: gy = -phi_dot, 131 LSB per deg/s)."""
    return round(-math.degrees(phi_dot_rps) * GYRO_LSB_PER_DPS)


def _fresh(lib: ctypes.CDLL) -> AccComp:
    c = AccComp()
    lib.accomp_reset(ctypes.byref(c))
    lib.accomp_set_scale(ctypes.byref(c), M_PER_COUNT, 1.0 / DT, R_M)
    return c


def _step(lib: ctypes.CDLL, c: AccComp, enc_sum: int, gy: int = 0) -> float:
    return float(lib.accomp_step(ctypes.byref(c), enc_sum, gy))


def test_the_struct_matches_the_header(lib: ctypes.CDLL) -> None:
    header = (SOURCE.parent / "accel_comp.h").read_text()
    assert "#define ACCOMP_STAGES 4 " in header
    # the filter's unit is fastmath's fixed-point angle (atan2 returns it)
    assert "#define ACCOMP_FRAC_BITS FM_ANGLE_FRAC_BITS " in header
    assert "#define FM_ANGLE_FRAC_BITS 12\n" in (SOURCE.parent / "fastmath.h").read_text()
    assert f"#define ACCOMP_L_IMU_M {L_IMU_M}f" in header


def test_scales_are_degrees_per_count_and_per_gyro_step(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    # one count of the sum's second difference: 17.1 m/s^2 of rim = 99.7 deg of "tilt"
    per_d2_deg = math.degrees(M_PER_COUNT / DT**2 / G)
    assert c.per_d2 * UNIT_DEG == pytest.approx(per_d2_deg, abs=UNIT_DEG)
    # one LSB of gyro change in a step: (r + l_imu) phi'' = 0.0438 deg
    per_dgy_deg = (R_M + L_IMU_M) / DT / (GYRO_LSB_PER_DPS * G)
    assert c.per_dgy * UNIT_DEG == pytest.approx(per_dgy_deg, abs=UNIT_DEG)


def test_constant_speed_and_rate_leave_nothing(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    outs = [_step(lib, c, 1000 + 14 * k, gy=-300) for k in range(300)]
    assert outs == [0.0] * 300  # the first two only prime the differences; a gyro bias is no phi''


def test_a_steady_acceleration_is_removed(lib: ctypes.CDLL) -> None:
    # (At 2 m/s^2, 0.2 g, the small-angle subtraction would be 0.16 deg off: 1.4 % of the
    # 11.5 deg it takes off; at 0.5 m/s^2 it is 0.002 deg.)
    a_mps2 = 0.5
    c = _fresh(lib)
    ax_raw = round(a_mps2 / G * LSB_PER_G)  # an upright chip on accelerating wheels
    angles, comps = [], []
    for k in range(400):
        x_m = 0.5 * a_mps2 * (k * DT) ** 2
        comp = _step(lib, c, math.floor(x_m / M_PER_COUNT))
        comps.append(comp)
        angles.append(tilt_deg(ax_raw, round(LSB_PER_G), comp))
    settled = slice(200, None)  # 100 stage time constants (alpha 1/4: 8 ms each)
    assert abs(sum(angles[settled]) / 200) < 0.01  # deg: reads upright (2.9 deg uncompensated)
    # What the count quantisation leaves (measured 0.89 deg; the first-order alpha = 1/16
    # filter used before left 6.2 deg: one count per step^2 is 99.7 deg, / 16).
    true_deg = math.degrees(a_mps2 / G)
    assert max(abs(comp - true_deg) for comp in comps[settled]) < 1.0


def test_rolling_at_any_speed_leaves_no_tilt_bias(lib: ctypes.CDLL) -> None:
    # Rolling steadily with a 0.5 deg lean on two equal wheels: the sum advances 0, 2 or 4
    # per step, so the second difference is a train of +-2 count spikes (+-200 deg of "tilt"
    # a step) whose pattern depends on the speed. Any mean the filter left would be a tilt
    # bias that depends on speed, which the position loop's speed feedback cannot tell from
    # a lean (the first-order filter's spikes, taken off inside the atan2, once cancelled
    # most of it: +1.5 deg per m/s). Measured now: within 0.0006 deg at every speed, the
    # ripple below 1 deg (it was +-12 deg).
    phi = math.radians(0.5)
    ax_raw, az_raw = round(LSB_PER_G * math.sin(phi)), round(LSB_PER_G * math.cos(phi))
    true_deg = math.degrees(math.atan2(ax_raw, az_raw))
    for v_mps in (-0.02, -0.013, 0.013, 0.021, 0.047, 0.33):
        c = _fresh(lib)
        angles = []
        for k in range(5000):
            wheel = math.floor(v_mps * k * DT / (2 * M_PER_COUNT))
            angles.append(tilt_deg(ax_raw, az_raw, _step(lib, c, 2 * wheel)))
        late = angles[1000:]
        assert sum(late) / len(late) == pytest.approx(true_deg, abs=0.002), v_mps
        assert max(abs(a - true_deg) for a in late) < 1.0, v_mps


def test_a_steady_accelerating_lean_reads_its_tilt(lib: ctypes.CDLL) -> None:
    # Leaning backward by 5 deg and accelerating backward at g tan(phi), phi'' = 0: the
    # chip reads ax = x'' cos phi + g sin phi = 0 ("upright"), az = g / cos phi.
    phi = math.radians(5.0)
    xdd = -G * math.tan(phi)
    ax_raw, az_raw = 0, round(LSB_PER_G / math.cos(phi))
    c = _fresh(lib)
    angles = []
    for k in range(500):
        x_m = 0.5 * xdd * (k * DT) ** 2
        counts = math.floor((x_m + R_M * phi) / M_PER_COUNT)  # wheel angle relative to the body
        angles.append(tilt_deg(ax_raw, az_raw, _step(lib, c, counts)))
    late = angles[250:]
    assert sum(late) / len(late) == pytest.approx(5.0, abs=0.1)


def test_the_chips_tangential_acceleration_is_removed(lib: ctypes.CDLL) -> None:
    # The body swings up with phi'' = -20 rad/s^2 about a still axle (x = 0): the chip, l_imu
    # above the axle, reads ax = g sin(phi) - l_imu phi'' (+9.3 deg of "tilt" at phi = 0),
    # the encoders count the wheels' rotation relative to the body (r phi), the gyro -phi'.
    # Taking off the encoders' rim term alone would leave -(r + l_imu) phi'' / g.
    pdd = -20.0
    c = _fresh(lib)
    errors, rim_only = [], []
    phi0, phid0 = math.radians(3.0), 0.6
    for k in range(120):
        t = k * DT
        phi = phi0 + phid0 * t + 0.5 * pdd * t * t
        phid = phid0 + pdd * t
        ax = round(LSB_PER_G * (math.sin(phi) - L_IMU_M * pdd / G))
        az = round(LSB_PER_G * math.cos(phi))
        comp = _step(lib, c, math.floor(R_M * phi / M_PER_COUNT), gyro_lsb(phid))
        errors.append(tilt_deg(ax, az, comp) - math.degrees(phi))
        rim_only.append(tilt_deg(ax, az, math.degrees(R_M * pdd / G)) - math.degrees(phi))
    late = slice(60, None)  # 15 stage time constants
    assert abs(np.mean(rim_only[late])) == pytest.approx(
        math.degrees((R_M + L_IMU_M) * 20.0 / G), rel=0.02
    )  # 13.2 deg
    assert abs(np.mean(errors[late])) < 0.05  # measured 0.0014 deg
    assert max(abs(e) for e in errors[late]) < 1.0  # the encoders' count steps: 0.72 deg


def test_glitches_are_clamped_and_cannot_overflow(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    for s in (0, 0, 0):
        _step(lib, c, s)
    out = _step(lib, c, 1_000_000, gy=32767)  # a counter glitch and a saturated gyro
    assert math.isfinite(out)
    assert c.y[0] * UNIT_DEG == pytest.approx(
        (64 * c.per_d2 + 32767 * c.per_dgy) / 4 * UNIT_DEG, rel=1e-6
    )  # |d2| clamped to 64 counts per step^2, one stage step of alpha 1/4
    # Absurd parameters (a 1-count encoder on 0.5 m wheels at 1 kHz) clamp the scales so that
    # no stage can overflow int32, whatever the inputs.
    lib.accomp_set_scale(ctypes.byref(c), math.pi * 0.5, 1000.0, 0.5)
    assert c.per_d2 == 2**21
    for k in range(200):
        out = _step(lib, c, (-1) ** k * 2_000_000_000, gy=(-1) ** k * 32767)
        assert math.isfinite(out)
        assert max(abs(y) for y in c.y) < 2**31


def test_reset_primes_again(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    for k in range(50):
        _step(lib, c, k * k, gy=k)
    assert any(c.y)
    lib.accomp_reset(ctypes.byref(c))
    assert _step(lib, c, 5000, gy=100) == 0.0
    assert _step(lib, c, 5100, gy=200) == 0.0
    assert not any(c.y)


def _balancing_run(motor_model: MotorModel) -> Run:
    """The paper's robot released at 5 deg, seed 3, on the model's drive and gains.

    DC motors: the robot file's simulator, the firmware's DC drive (drive_mode 1; the
    motor constants' defaults are the file's) and the file's weights designed on the
    wheeled model. The ideal force source: the paper's cart, its gains, duty = u / u_max.
    """
    if motor_model == "ideal_force":
        return _start(SimConfig(seed=3, tilt_deg=5.0, motor_model="ideal_force"))
    robot = load_robot()
    design = design_for_robot(robot, model="wheeled")
    params = msgspec.structs.replace(msg.Params.defaults(), **design.gains, drive_mode=1)
    return _start(
        SimConfig.from_robot(robot, motor_model="dc", seed=3, tilt_deg=5.0), params=params
    )


@pytest.mark.sim
@pytest.mark.slow
@pytest.mark.parametrize("motor_model", ["dc", "ideal_force"])
def test_balancing_the_accelerometer_angle_stays_near_the_true_tilt(
    motor_model: MotorModel,
) -> None:
    """The real ELF, 30 s balancing without pushes (seed 3, 5 deg release).

    TELEMETRY's ``acc_angle_deg`` against the simulator's true phi, measured (deg RMS,
    peak): DC motors 0.54, 2.2; the ideal force source 0.51, 2.6. With the first-order
    filter before: 3.9, 12.7 and 5.4, 12.8 (a sawtooth); the uncompensated atan2 is
    0.25 and 0.20 deg RMS off, the wheels barely accelerate.
    """
    run = _balancing_run(motor_model)
    try:
        settled_s = run.released_t_s + 3.0
        run.station.wait_t(settled_s + 30.0, timeout_s=240.0)
        tel = run.station.telemetry()
        truth = list(run.station.truth)
    finally:
        _stop(run)
    tt = np.array([s.t_sim_s for s in truth])
    phi_deg = np.degrees([s.phi_rad for s in truth])
    t_s = np.array([t.t_us * 1e-6 for t in tel])
    sel = (t_s >= settled_s) & (t_s <= settled_s + 30.0) & (t_s <= tt[-1])
    assert sel.sum() > 0.95 * 30 * 500  # a TELEMETRY frame per iteration
    assert tel[-1].mode == Mode.ARMED
    err = np.array([t.acc_angle_deg for t in tel])[sel] - np.interp(t_s[sel], tt, phi_deg)
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 2.0, f"acc_angle_deg {rms:.2f} deg RMS off the true tilt"
    assert rms < 1.0
    assert abs(float(np.mean(err))) < 0.05  # no bias for the Kalman filter to follow
    kf = np.array([t.kf_angle_deg for t in tel])[sel] - np.interp(t_s[sel], tt, phi_deg)
    assert float(np.sqrt(np.mean(kf**2))) < 0.1
