import math

import numpy as np
import pytest

from groundstation.listener import SimTruth
from groundstation.ui.live_model import LiveModel
from groundstation.ui.robot3d import body_wxyz, pitch_wxyz
from groundstation.ui.status import RecordingState, format_status
from protocol.codec import Received
from protocol.messages import Hello, Telemetry
from protocol.spec import Mode


def telemetry(t_us, phi_deg, mode=Mode.READY, enc=0, J=0.0):
    return Telemetry(
        t_us,
        0,
        0,
        16384,
        0,
        0,
        0,
        phi_deg + 0.1,
        0.5,
        phi_deg,
        0.02,
        enc,
        enc,
        -0.3,
        J,
        int(mode),
        0,
        900,
        0,
        0,
    )


def feed(model, n, *, rate_hz=500.0, t0_us=0, t0_ns=1_000_000_000_000, phi=lambda i: 1.0):
    for i in range(n):
        t_us = (t0_us + int(i * 1e6 / rate_hz)) & 0xFFFFFFFF
        model.on_received(
            t0_ns + int(i * 1e9 / rate_hz) + 3_000_000,
            Received(i & 0xFFFF, telemetry(t_us, phi(i))),
        )


def test_window_holds_the_last_seconds_on_the_robots_clock():
    m = LiveModel(capacity=20000)
    m.on_received(0, Received(0, Hello(1, 1, 0, 0, 0, 0, 500, 0, 0, 0, 2, 0)))
    feed(m, 7500)  # 15 s at 500 Hz
    w = m.window(10.0)
    t = w.col("t_s")
    assert t[-1] - t[0] == pytest.approx(10.0, abs=0.003)
    assert np.all(np.diff(t) == pytest.approx(0.002))
    assert w.first_index == 7500 - w.size
    assert w.col("kf_angle_deg")[-1] == 1.0


def test_the_robot_clock_wrap_keeps_time_monotonic():
    m = LiveModel()
    feed(m, 2000, t0_us=(1 << 32) - 1_000_000)  # wraps after 1 s
    t = m.window(10.0).col("t_s")
    assert np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(3.998, abs=1e-3)


def test_truth_lands_on_the_robot_time_line():
    m = LiveModel()
    t0_ns = 5_000_000_000_000
    for i in range(1000):
        t_us = int(i * 2000)
        t_ns = t0_ns + i * 2_000_000 + 3_000_000  # 3 ms link delay
        m.on_received(t_ns, Received(i, telemetry(t_us, 2.0)))
        if i % 5 == 0:
            m.on_truth(t_ns - 2_000_000, SimTruth(t_us * 1e-6, 2.5, 0.0, 0.1, 0.0))
    w = m.window(10.0)
    assert w.truth_t_s.size == 200
    # Mapped with the telemetry's smallest delay: off by the difference of the two
    # delays (2 ms here), not by the whole delay.
    assert w.truth_t_s[-1] == pytest.approx(995 * 0.002, abs=0.0025)
    assert np.all(w.truth_phi_deg == 2.5)


def test_encoders_give_the_wheel_travel_and_arming_records_x0():
    m = LiveModel()
    cpr, r = 1496, 0.0325
    m.on_received(0, Received(0, telemetry(0, 1.0, Mode.READY)))
    m.on_received(1, Received(1, telemetry(2000, 3.0, Mode.ARMED, enc=cpr)))
    st = m.status()
    assert st.x_m == pytest.approx(2 * math.pi * r)
    assert st.arm_state == (pytest.approx(math.radians(3.0)), pytest.approx(math.radians(0.5)))
    text = format_status(st, RecordingState(), now_s=m.now_s(), sim=False)
    assert "ARMED" in text
    assert "x:** +0.204 m" in text


def test_pitch_signs_follow_the_hardware_contract():
    # phi > 0 leans the top backward (toward -x): the body's +Z tips toward -X.
    w, x, y, z = body_wxyz(10.0)
    # Rotate the body's up vector (0, 0, 1) by the quaternion (about Y only).
    tip_x = 2 * (x * z + w * y)
    assert tip_x == pytest.approx(-math.sin(math.radians(10.0)))
    assert pitch_wxyz(math.pi)[0] == pytest.approx(0.0, abs=1e-12)
