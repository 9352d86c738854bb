"""The real firmware ELF in the simulated robot, through pyserial and the wire protocol.

Needs ``firmware/build/robot.elf`` (built by ``make -C firmware`` if missing).
The acceptance figures of issue 4 that the paper's design does not reach in
this plant are strict xfails with the reason measured here: the paper's
2-state LQR with the angle+bias Kalman filter has an unstable closed-loop
mode on the full cart-pendulum. A steady accelerating lean (x'' = -g tan phi)
looks upright to the accelerometer and still to the gyro, so the estimate
follows it and the lean grows: +0.70 /s with R = 1, +1.19 /s with R = 0.03
(linearised loop at 500 Hz; the simulation shows the same doubling time).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import msgspec
import numpy as np
import pytest

from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware
from protocol import messages as msg
from protocol.spec import (
    PROTOCOL_VERSION,
    SPEC_HASH,
    Command,
    CommandStatus,
    Fault,
    Mode,
    ResetCause,
)

from .station import Station

pytestmark = pytest.mark.sim


@dataclass
class Run:
    robot: SimulatedRobot
    station: Station
    released_t_s: float

    def truth_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        tr = list(self.station.truth)
        return np.array([s.t_sim_s for s in tr]), np.array([math.degrees(s.phi_rad) for s in tr])


def _start(cfg: SimConfig, *, kf_r: float | None = None) -> Run:
    robot = SimulatedRobot(ensure_firmware(), config=cfg, fast=True)
    station = Station(robot)
    station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
    if kf_r is not None:
        ack = station.set_params(msgspec.structs.replace(msg.Params.defaults(), kf_r=kf_r))
        assert ack.status == 0
        assert ack.params.kf_r == pytest.approx(kf_r)
    ack = station.command(Command.ARM)
    assert ack.status == CommandStatus.OK
    assert ack.mode == Mode.ARMED
    released = robot.wait_event("released", timeout_s=30)["t"]
    return Run(robot, station, released)


def _stop(run: Run) -> None:
    run.station.close()
    run.robot.close()


@pytest.fixture(scope="module")
def balancing() -> Iterator[Run]:
    run = _start(SimConfig(seed=3, tilt_deg=5.0))
    run.station.wait_t(run.released_t_s + 3.0)
    yield run
    _stop(run)


def test_hello_arrives_through_pyserial(balancing: Run) -> None:
    hello = balancing.station.messages(msg.Hello)
    assert hello
    h = hello[0]
    assert h.proto_version == PROTOCOL_VERSION
    assert h.spec_hash == SPEC_HASH
    assert h.loop_hz == 500
    assert h.param_hash == msg.params_hash(msg.Params.defaults())


def test_telemetry_flows_at_500_hz_without_loss(balancing: Run) -> None:
    tel = balancing.station.telemetry()
    t_us = np.array([t.t_us for t in tel], dtype=np.int64)
    assert len(tel) > 1500
    steps = np.diff(t_us)
    assert np.median(steps) == 2000
    span_s = (t_us[-1] - t_us[0]) * 1e-6
    assert len(tel) / span_s == pytest.approx(500.0, rel=0.01)
    stats = balancing.station.decoder.stats
    assert stats.lost_frames == 0
    assert stats.crc_errors == 0
    assert stats.framing_errors == 0
    assert balancing.robot.status()["bytes_dropped"] == 0


def test_mcu_clock_is_simulated_time(balancing: Run) -> None:
    tel = balancing.station.telemetry()[-1]
    status = balancing.robot.status()
    assert tel.t_us * 1e-6 <= status["t"]
    assert tel.t_us * 1e-6 > status["t"] - 0.5


def test_released_once_armed_and_balances(balancing: Run) -> None:
    tt, phi = balancing.truth_arrays()
    rel = balancing.released_t_s
    window = (tt > rel + 1.5) & (tt < rel + 3.0)
    assert window.sum() > 300  # of 750 at 500 Hz (a slow client loses some)
    assert np.max(np.abs(phi[window])) < 1.0
    before = tt < rel - 0.01
    assert np.allclose(phi[before], 5.0)


def test_kalman_angle_tracks_the_true_angle(balancing: Run) -> None:
    tt, phi = balancing.truth_arrays()
    tel = balancing.station.telemetry()
    kt = np.array([t.t_us * 1e-6 for t in tel])
    kf = np.array([t.kf_angle_deg for t in tel])
    acc = np.array([t.acc_angle_deg for t in tel])
    sel = (kt > balancing.released_t_s) & (kt < balancing.released_t_s + 3.0)
    err = kf[sel] - np.interp(kt[sel], tt, phi)
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 0.5
    # the accelerometer alone is far worse: the catch after the release
    # accelerates the cart, which corrupts the accelerometer angle
    acc_err = np.abs(acc[sel] - np.interp(kt[sel], tt, phi))
    assert acc_err.max() > 3 * np.abs(err).max()
    assert acc_err.max() > 5.0


def test_encoders_follow_the_wheels(balancing: Run) -> None:
    truth = list(balancing.station.truth)
    t_truth = np.array([s.t_sim_s for s in truth])
    checked = 0
    for tel in balancing.station.telemetry()[-400::10]:
        k = int(np.argmin(np.abs(t_truth - tel.t_us * 1e-6)))
        if abs(t_truth[k] - tel.t_us * 1e-6) > 0.0011:
            continue  # the truth stream drops records for a slow client
        s = truth[k]
        assert tel.enc_left == tel.enc_right
        # wheel angle relative to the body, counted from the start (held at 5 deg)
        counts = (s.x_m / 0.0325 + s.phi_rad - math.radians(5.0)) / (2 * math.pi) * 1496
        assert tel.enc_left == pytest.approx(counts, abs=4)
        checked += 1
    assert checked >= 10
    assert abs(balancing.station.telemetry()[-1].enc_left) > 100  # it drifts: x is not held


def test_kalman_r_1_beats_r_0_03() -> None:
    """Why the paper chose R = 1: with the library default 0.03 the estimate follows the
    accelerometer, which cart acceleration corrupts, and the robot does not settle."""
    worse = _start(SimConfig(seed=3, tilt_deg=5.0), kf_r=0.03)
    try:
        worse.station.wait_t(worse.released_t_s + 2.5)
        tt, phi = worse.truth_arrays()
        tel = worse.station.telemetry()
    finally:
        _stop(worse)
    kt = np.array([t.t_us * 1e-6 for t in tel])
    kf = np.array([t.kf_angle_deg for t in tel])
    sel = (kt > worse.released_t_s + 0.2) & (kt < worse.released_t_s + 2.0)
    rms_003 = float(np.sqrt(np.mean((kf[sel] - np.interp(kt[sel], tt, phi)) ** 2)))
    win = (tt > worse.released_t_s + 1.5) & (tt < worse.released_t_s + 2.5)
    assert rms_003 > 1.0
    assert np.max(np.abs(phi[win])) > 3.0  # never settles


def test_imu_unplugged_faults_and_stops_the_motors() -> None:
    run = _start(SimConfig(seed=4, tilt_deg=5.0))
    try:
        run.station.wait_t(run.released_t_s + 1.0)
        run.robot.set_imu_connected(False)
        t_off = run.robot.status()["t"]
        run.station.wait_for(
            lambda: any(t.mode == Mode.FAULT for t in run.station.telemetry()), 10.0
        )
        run.station.wait_t(t_off + 0.5)
        tel = run.station.telemetry()
    finally:
        _stop(run)
    fault = next(t for t in tel if t.mode == Mode.FAULT)
    assert fault.fault == Fault.IMU_TIMEOUT
    assert fault.t_us * 1e-6 - t_off < 0.1
    after = [s for s in run.station.truth if s.t_sim_s > fault.t_us * 1e-6 + 0.01]
    assert after
    assert all(s.u_n == 0.0 for s in after)


def test_a_fall_trips_the_tilt_cutoff() -> None:
    # With an ideal force source the saturated wheels reach several m/s, and the
    # encoder interrupts (~50k/s) overrun the loop first (FAULT OVERRUN). The
    # DC motor model limits the wheels to the 25GA370's ~1 m/s.
    run = _start(SimConfig(seed=5, tilt_deg=5.0, motor_vnl_mps=1.0))
    try:
        run.station.wait_t(run.released_t_s + 1.0)
        run.robot.push(8.0)  # far beyond what u_max can catch
        run.robot.wait_event("fallen", timeout_s=20)
        run.station.wait_for(
            lambda: any(t.mode == Mode.FAULT for t in run.station.telemetry()), 10.0
        )
        t_fault = next(t for t in run.station.telemetry() if t.mode == Mode.FAULT)
        run.station.wait_t(t_fault.t_us * 1e-6 + 0.3)
    finally:
        _stop(run)
    assert t_fault.fault == Fault.TILT
    assert abs(t_fault.kf_angle_deg) > 40.0
    after = [s for s in run.station.truth if s.t_sim_s > t_fault.t_us * 1e-6 + 0.01]
    assert after
    assert all(s.u_n == 0.0 for s in after)


@pytest.fixture(scope="module")
def long_run() -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
    run = _start(SimConfig(seed=3, tilt_deg=5.0))
    try:
        run.station.wait_t(run.released_t_s + 6.0)
        tt, phi = run.truth_arrays()
    finally:
        _stop(run)
    yield run.released_t_s, tt, phi


def _linear_loop_growth_rate(kf_r: float) -> float:
    """Fastest closed-loop eigenvalue (1/s) of the linearised plant + Kalman + LQR at 500 Hz.

    Plant: eq. (15) with b = 0.1; accelerometer angle phi + (x'' - h phi'')/g
    (h = 0.08 m), gyro phi_dot; the angle+bias filter (Q_angle 0.001, Q_bias
    0.003, R) at its steady-state gain; u = -(K1 angle + K2 (rate - bias)).
    """
    from scipy.linalg import expm

    big_m = small_m = 0.285
    lc, g, ic, b, h, dt = 0.0565, 9.8, 0.003639165, 0.1, 0.08, 0.002
    k1, k2, deg = 29.6942, 4.1158, 180.0 / math.pi
    q = ic * (big_m + small_m) + big_m * small_m * lc**2
    j = ic + small_m * lc**2
    a = np.array(
        [
            [0, 1, 0, 0],
            [0, -j * b / q, small_m**2 * g * lc**2 / q, 0],
            [0, 0, 0, 1],
            [0, -small_m * lc * b / q, small_m * g * lc * (big_m + small_m) / q, 0],
        ]
    )
    bu = np.array([0, j / q, 0, small_m * lc / q])
    ad = expm(a * dt)
    bd = sum(expm(a * dt * (i + 0.5) / 200) @ bu * dt / 200 for i in range(200))
    p = np.zeros((2, 2))
    for _ in range(100_000):  # the filter's covariance recursion to steady state
        p00 = p[0, 0] + dt * (dt * p[1, 1] - p[0, 1] - p[1, 0] + 0.001)
        p01, p10, p11 = p[0, 1] - dt * p[1, 1], p[1, 0] - dt * p[1, 1], p[1, 1] + 0.003 * dt
        s = p00 + kf_r
        g0, g1 = p00 / s, p10 / s
        p = np.array([[p00 - g0 * p00, p01 - g0 * p01], [p10 - g1 * p00, p11 - g1 * p01]])
    # z = [x, x_dot, phi, phi_dot, angle_deg, bias_dps]
    cu = np.zeros(6)
    cu[4], cu[3], cu[5] = -k1 / deg, -k2, k2 / deg
    z = np.zeros((6, 6))
    z[:4, :4] = ad
    z[:4, :] += np.outer(bd, cu)
    xdd = np.r_[a[1], 0, 0] + bu[1] * cu
    pdd = np.r_[a[3], 0, 0] + bu[3] * cu
    acc = np.r_[0, 0, deg, 0, 0, 0] + (xdd - h * pdd) / g * deg
    pred = np.r_[0, 0, 0, dt * deg, 1, -dt]
    z[4] = pred + g0 * (acc - pred)
    z[5] = np.r_[0, 0, 0, 0, 0, 1] + g1 * (acc - pred)
    return float(max((np.log(np.linalg.eigvals(z).astype(complex)) / dt).real))


def test_lean_grows_at_the_rate_the_linearised_loop_predicts(
    long_run: tuple[float, np.ndarray, np.ndarray],
) -> None:
    """The simulated robot shows the design's slow unstable mode, at the predicted rate."""
    rel, tt, phi = long_run
    predicted = _linear_loop_growth_rate(1.0)
    assert predicted == pytest.approx(0.70, abs=0.02)
    assert _linear_loop_growth_rate(0.03) > predicted  # R = 0.03 is worse
    sel = (tt > rel + 3.0) & (tt < rel + 6.0)
    envelope = np.abs(phi[sel])
    slope = np.polyfit(tt[sel], np.log(np.maximum(envelope, 1e-3)), 1)[0]
    assert slope == pytest.approx(predicted, rel=0.25)


@pytest.mark.xfail(
    strict=True,
    reason="unstable accelerating-lean mode of the paper's design (+0.70/s, see module doc)",
)
def test_acceptance_stays_within_1_deg_from_3_s_after_release(
    long_run: tuple[float, np.ndarray, np.ndarray],
) -> None:
    rel, tt, phi = long_run
    late = tt > rel + 3.0
    assert np.max(np.abs(phi[late])) < 1.0


@pytest.mark.xfail(
    strict=True,
    reason="unstable accelerating-lean mode of the paper's design (+0.70/s, see module doc)",
)
def test_acceptance_push_of_1_rad_s_recovers_within_1_s() -> None:
    run = _start(SimConfig(seed=3, tilt_deg=5.0))
    try:
        run.station.wait_t(run.released_t_s + 2.0)
        t_push = run.robot.request("push 1.0")["t"]
        run.station.wait_t(t_push + 2.0)
        tt, phi = run.truth_arrays()
    finally:
        _stop(run)
    after = (tt > t_push) & (np.abs(phi) >= 1.0)
    recovery_s = (tt[after][-1] - t_push) if after.any() else 0.0
    assert recovery_s < 1.0


def test_reboot_keeps_the_simulation_running() -> None:
    """REBOOT is a watchdog reset: simavr's reset empties the timer pool, the harness re-arms."""
    robot = SimulatedRobot(ensure_firmware(), config=SimConfig(seed=6), fast=True)
    station = Station(robot, truth_hz=0)
    try:
        station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
        ack = station.command(Command.REBOOT)
        assert ack.status == CommandStatus.OK
        t_reboot = robot.status()["t"]
        station.wait_for(lambda: len(station.messages(msg.Hello)) >= 2, 30.0)
        station.wait_for(lambda: robot.status()["t"] > t_reboot + 1.5, 30.0)
        status = robot.status()
        hello = station.messages(msg.Hello)[-1]
    finally:
        station.close()
        robot.close()
    assert status["avr_resets"] == 1
    assert hello.reset_cause == ResetCause.SOFTWARE
    assert station.decoder.stats.lost_frames == 0


def test_with_a_gravity_only_accelerometer_the_design_holds_and_recovers() -> None:
    """What the sensor model adds: with an accelerometer that senses gravity only (what the
    Kalman design assumes), the same firmware stays within 1 deg and recovers a 1 rad/s push
    in ~0.2 s, as the nominal model predicts; the real chip's cart acceleration is what
    makes the design's slow mode unstable."""
    run = _start(SimConfig(seed=3, tilt_deg=5.0, accel_gravity_only=True))
    try:
        run.station.wait_t(run.released_t_s + 3.0)
        t_push = run.robot.request("push 1.0")["t"]
        run.station.wait_t(t_push + 3.0)
        tt, phi = run.truth_arrays()
    finally:
        _stop(run)
    steady = (tt > run.released_t_s + 1.5) & (tt < t_push)
    assert np.max(np.abs(phi[steady])) < 1.0
    after = (tt > t_push) & (np.abs(phi) >= 1.0)
    recovery_s = float(tt[after][-1] - t_push) if after.any() else 0.0
    assert 0.05 < recovery_s < 0.5
    assert np.max(np.abs(phi[tt > t_push + 0.5])) < 1.0
