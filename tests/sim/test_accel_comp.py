"""The firmware's wheel-acceleration compensation (``firmware/core/accel_comp.c``), host-compiled.

The C file is built into a shared library and called through ctypes with
encoder sums as the firmware passes them; it returns the rim's acceleration in
accelerometer counts, which the firmware takes off the accelerometer's angle
(``tilt_deg`` below does what ``robot.c`` does).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import pytest

from groundstation.sim._harness import REPO_ROOT

SOURCE = REPO_ROOT / "firmware" / "core" / "accel_comp.c"
G, LSB_PER_G, R_M, CPR, DT = 9.80665, 16384.0, 0.0325, 1496.0, 0.002
M_PER_COUNT = math.pi * R_M / CPR  # rim travel per count of the sum left + right


class AccComp(ctypes.Structure):
    _fields_ = (
        ("sum_prev", ctypes.c_int32),
        ("dsum_prev", ctypes.c_int32),
        ("primed", ctypes.c_uint8),
        ("lsb_per_d2", ctypes.c_int32),
        ("acc16", ctypes.c_int32),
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
    so.accomp_set_scale.argtypes = [ctypes.POINTER(AccComp), ctypes.c_float, ctypes.c_float]
    so.accomp_reset.argtypes = [ctypes.POINTER(AccComp)]
    so.accomp_step.argtypes = [ctypes.POINTER(AccComp), ctypes.c_int32]
    so.accomp_step.restype = ctypes.c_int16
    return so


def tilt_deg(ax: int, az: int, rim: int) -> float:
    """The accelerometer's tilt as robot.c computes it: atan2 of the raw counts, less the rim."""
    return math.degrees(math.atan2(ax, az)) - rim * (math.degrees(1.0) / LSB_PER_G)


def _fresh(lib: ctypes.CDLL) -> AccComp:
    c = AccComp()
    lib.accomp_reset(ctypes.byref(c))
    lib.accomp_set_scale(ctypes.byref(c), M_PER_COUNT, 1.0 / DT)
    return c


def test_scale_is_counts_of_ax_per_count_per_step_squared(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    expected = M_PER_COUNT / DT**2 / G * LSB_PER_G  # 28,507 at 500 Hz and 1496 cpr
    assert c.lsb_per_d2 == pytest.approx(expected, abs=1.0)


def test_constant_speed_has_no_rim_acceleration(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    outs = [lib.accomp_step(ctypes.byref(c), 1000 + 14 * k) for k in range(300)]
    assert outs == [0] * 300  # the first two only prime the differences


def test_a_steady_acceleration_is_removed(lib: ctypes.CDLL) -> None:
    # (At 2 m/s^2, 0.2 g, the small-angle subtraction would be 0.16 deg off: 1.4 % of the
    # 11.5 deg it takes off; at 0.5 m/s^2 it is 0.002 deg.)
    a_mps2 = 0.5
    c = _fresh(lib)
    ax_raw = round(a_mps2 / G * LSB_PER_G)  # an upright chip on accelerating wheels
    angles, rims = [], []
    for k in range(400):
        x_m = 0.5 * a_mps2 * (k * DT) ** 2
        rim = lib.accomp_step(ctypes.byref(c), math.floor(x_m / M_PER_COUNT))
        rims.append(rim)
        angles.append(tilt_deg(ax_raw, round(LSB_PER_G), rim))
    settled = slice(200, None)  # 12 time constants (alpha 1/16: 31 ms)
    assert abs(sum(angles[settled]) / 200) < 0.01  # deg: reads upright (2.9 deg uncompensated)
    # The rim's count quantisation is left: one count per step^2 through alpha = 1/16
    # (1,782 counts of ax = 0.11 g, zero mean; the Kalman filter's R = 1 averages it).
    assert max(abs(r - ax_raw) for r in rims[settled]) <= c.lsb_per_d2 / 16 + 30


def test_rolling_at_any_speed_leaves_no_tilt_bias(lib: ctypes.CDLL) -> None:
    # Rolling steadily with a 0.5 deg lean on two equal wheels: the sum advances 0, 2 or 4
    # per step, so the second difference is a train of +-2 count spikes (+-12 deg of ax
    # through the filter) whose pattern depends on the speed. Taken off inside the atan2
    # (as the firmware did before), the curvature turns them into a tilt bias that depends
    # on speed and cancelled the position loop's speed feedback; off the angle it is gone.
    phi = math.radians(0.5)
    ax_raw, az_raw = round(LSB_PER_G * math.sin(phi)), round(LSB_PER_G * math.cos(phi))
    true_deg = math.degrees(math.atan2(ax_raw, az_raw))
    inside_bias = []
    for v_mps in (-0.02, -0.013, 0.013, 0.021, 0.047, 0.33):
        c = _fresh(lib)
        linear, inside = [], []
        for k in range(5000):
            wheel = math.floor(v_mps * k * DT / (2 * M_PER_COUNT))
            rim = lib.accomp_step(ctypes.byref(c), 2 * wheel)
            linear.append(tilt_deg(ax_raw, az_raw, rim))
            inside.append(math.degrees(math.atan2(ax_raw - rim, az_raw)))
        late = slice(1000, None)
        assert sum(linear[late]) / 4000 == pytest.approx(true_deg, abs=0.003)
        inside_bias.append(sum(inside[late]) / 4000 - true_deg)
    # measured: +0.016 deg at 0.013 m/s, -0.024 deg at -0.013 m/s
    assert max(inside_bias) > 0.01
    assert min(inside_bias) < -0.01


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
        angles.append(tilt_deg(ax_raw, az_raw, lib.accomp_step(ctypes.byref(c), counts)))
    late = angles[250:]
    assert sum(late) / len(late) == pytest.approx(5.0, abs=0.1)


def test_saturates_to_int16_and_clamps_glitches(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    for s in (0, 0, 0):
        lib.accomp_step(ctypes.byref(c), s)
    out = lib.accomp_step(ctypes.byref(c), 1_000_000)  # a counter glitch
    assert out == 32767
    assert c.acc16 == 64 * c.lsb_per_d2  # |d2| clamped to 64 counts per step^2


def test_reset_primes_again(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    for k in range(50):
        lib.accomp_step(ctypes.byref(c), k * k)
    assert c.acc16 != 0
    lib.accomp_reset(ctypes.byref(c))
    assert lib.accomp_step(ctypes.byref(c), 5000) == 0
    assert lib.accomp_step(ctypes.byref(c), 5100) == 0
    assert c.acc16 == 0
