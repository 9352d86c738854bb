"""The firmware's wheel-acceleration compensation (``firmware/core/accel_comp.c``), host-compiled.

The C file is built into a shared library and called through ctypes with
encoder sums and raw ax counts as the firmware passes them.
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
    so.accomp_step.argtypes = [ctypes.POINTER(AccComp), ctypes.c_int32, ctypes.c_int16]
    so.accomp_step.restype = ctypes.c_int16
    return so


def _fresh(lib: ctypes.CDLL) -> AccComp:
    c = AccComp()
    lib.accomp_reset(ctypes.byref(c))
    lib.accomp_set_scale(ctypes.byref(c), M_PER_COUNT, 1.0 / DT)
    return c


def test_scale_is_counts_of_ax_per_count_per_step_squared(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    expected = M_PER_COUNT / DT**2 / G * LSB_PER_G  # 28,507 at 500 Hz and 1496 cpr
    assert c.lsb_per_d2 == pytest.approx(expected, abs=1.0)


def test_constant_speed_leaves_ax_alone(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    outs = [lib.accomp_step(ctypes.byref(c), 1000 + 14 * k, 1234) for k in range(300)]
    assert outs == [1234] * 300  # the first two only prime the differences


def test_a_steady_acceleration_is_removed(lib: ctypes.CDLL) -> None:
    a_mps2 = 2.0
    c = _fresh(lib)
    ax_raw = round(a_mps2 / G * LSB_PER_G)  # an upright chip on accelerating wheels
    outs = []
    for k in range(400):
        x_m = 0.5 * a_mps2 * (k * DT) ** 2
        outs.append(lib.accomp_step(ctypes.byref(c), math.floor(x_m / M_PER_COUNT), ax_raw))
    settled = outs[200:]  # 12 time constants (alpha 1/16: 31 ms)
    assert abs(sum(settled) / len(settled)) < 0.01 * ax_raw  # reads upright
    # what is left is the count quantisation: one count per step^2 through alpha = 1/16
    # (1,782 counts of ax = 0.11 g, zero mean; the Kalman filter's R = 1 averages it)
    assert max(abs(v) for v in settled) <= c.lsb_per_d2 / 16 + 30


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
        ax = lib.accomp_step(ctypes.byref(c), counts, ax_raw)
        angles.append(math.degrees(math.atan2(ax, az_raw)))
    late = angles[250:]
    assert sum(late) / len(late) == pytest.approx(5.0, abs=0.1)


def test_saturates_to_int16_and_clamps_glitches(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    for s in (0, 0, 0):
        lib.accomp_step(ctypes.byref(c), s, 0)
    out = lib.accomp_step(ctypes.byref(c), 1_000_000, -32000)  # a counter glitch
    assert out == -32768
    assert c.acc16 == 64 * c.lsb_per_d2  # |d2| clamped to 64 counts per step^2


def test_reset_primes_again(lib: ctypes.CDLL) -> None:
    c = _fresh(lib)
    for k in range(50):
        lib.accomp_step(ctypes.byref(c), k * k, 0)
    assert c.acc16 != 0
    lib.accomp_reset(ctypes.byref(c))
    assert lib.accomp_step(ctypes.byref(c), 5000, 77) == 77
    assert lib.accomp_step(ctypes.byref(c), 5100, 77) == 77
    assert c.acc16 == 0
