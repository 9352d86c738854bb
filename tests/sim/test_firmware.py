"""The real firmware ELF in the simulated robot, through pyserial and the wire protocol.

Needs ``firmware/build/robot.elf`` (built by ``make -C firmware`` if missing).
Issue 4's acceptance with the paper's default gains, on the default robot (DC
gear motors, the firmware's DC drive): |phi| < 1 deg from 3 s after release,
a 1.0 rad/s push recovered within 1 s, no lost frames (seeds 3, 7, 11). What
reproduces the paper (R = 1 against R = 0.03, the accelerometer's corruption,
the gravity-only chip, a fall with --motor-vnl) runs on the paper's cart: the
ideal force source with ``drive_mode = 0``. The chip senses the wheels'
acceleration (a steady accelerating lean reads upright and still: an
unstable mode of the paper's design, +0.70 /s, see ``test_loop_model``); the
firmware takes the encoders' acceleration out of ax (``firmware/core/accel_comp.c``).
Measured (seed 3, push 1 rad/s): on the paper's cart recovery 0.15 s with R = 1,
0.56 s with R = 0.03, Kalman error 0.019 vs 0.067 deg RMS; on the DC robot
0.31 s and 0.50 s, 0.018 vs 0.056 deg. The issue's "R = 0.03: 9-17 deg RMS,
never settles" came from a model with the acceleration's sign flipped
(``test_loop_model``); the real-sign contrast is the one asserted here.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import msgspec
import numpy as np
import pytest

from groundstation.sim import MotorModel, SimConfig, SimulatedRobot, ensure_firmware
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


def _start(cfg: SimConfig, *, kf_r: float | None = None, params: msg.Params | None = None) -> Run:
    """Boot, apply ``params`` (or the defaults with ``kf_r``) if given, ARM, wait for release.

    On the ideal force source (the paper's cart) the firmware drives linearly,
    ``drive_mode = 0`` (duty = u / u_max: the force is u), sent with the rest: its default
    is the DC-motor drive, which on that plant would not deliver u.
    """
    robot = SimulatedRobot(ensure_firmware(), config=cfg, fast=True)
    station = Station(robot)
    try:
        station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
        if kf_r is not None:
            params = msgspec.structs.replace(params or msg.Params.defaults(), kf_r=kf_r)
        if cfg.motor_model == "ideal_force":
            params = msgspec.structs.replace(params or msg.Params.defaults(), drive_mode=0)
        if params is not None:
            ack = station.set_params(params)
            assert ack.status == 0, ack
            assert ack.params.kf_r == pytest.approx(params.kf_r)
            assert ack.params.drive_mode == params.drive_mode
        ack = station.command(Command.ARM)
        assert ack.status == CommandStatus.OK
        assert ack.mode == Mode.ARMED
        released = robot.wait_event("released", timeout_s=30)["t"]
    except BaseException:
        station.close()
        robot.close()
        raise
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


@pytest.fixture(scope="module")
def paper_balancing() -> Iterator[Run]:
    """The paper's cart: the ideal force source, the paper's gains, ``drive_mode = 0``."""
    run = _start(SimConfig(seed=3, tilt_deg=5.0, motor_model="ideal_force"))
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


def test_kalman_angle_tracks_the_true_angle(paper_balancing: Run) -> None:
    balancing = paper_balancing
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


@dataclass(frozen=True)
class PushRun:
    """A run released at 5 deg and pushed by 1.0 rad/s 4 s later, kept after the robot stops."""

    released_t_s: float
    push_t_s: float
    tt: np.ndarray  # truth time (s) and phi (deg)
    phi_deg: np.ndarray
    kt: np.ndarray  # telemetry time (s) and Kalman angle (deg)
    kf_deg: np.ndarray
    lost_frames: int
    crc_errors: int
    bytes_dropped: int

    def kf_rms_deg(self, t0_s: float, t1_s: float) -> float:
        sel = (self.kt > t0_s) & (self.kt < t1_s)
        err = self.kf_deg[sel] - np.interp(self.kt[sel], self.tt, self.phi_deg)
        return float(np.sqrt(np.mean(err**2)))

    def recovery_s(self) -> float:
        """Time from the push until |phi| < 1 deg for good."""
        bad = (self.tt > self.push_t_s) & (np.abs(self.phi_deg) >= 1.0)
        assert self.tt[-1] > self.push_t_s + 2.0
        return float(self.tt[bad][-1] - self.push_t_s) if bad.any() else 0.0


@functools.cache
def _pushed_run(
    seed: int, kf_r: float = 1.0, gravity_only: bool = False, motor_model: MotorModel = "dc"
) -> PushRun:
    run = _start(
        SimConfig(
            seed=seed, tilt_deg=5.0, accel_gravity_only=gravity_only, motor_model=motor_model
        ),
        kf_r=None if kf_r == 1.0 else kf_r,
    )
    try:
        run.station.wait_t(run.released_t_s + 4.0)
        t_push = run.robot.request("push 1.0")["t"]
        run.station.wait_t(t_push + 2.5)
        tt, phi = run.truth_arrays()
        tel = run.station.telemetry()
        stats = run.station.decoder.stats
        dropped = run.robot.status()["bytes_dropped"]
    finally:
        _stop(run)
    return PushRun(
        run.released_t_s,
        t_push,
        tt,
        phi,
        np.array([t.t_us * 1e-6 for t in tel]),
        np.array([t.kf_angle_deg for t in tel]),
        stats.lost_frames,
        stats.crc_errors,
        dropped,
    )


ACCEPTANCE_SEEDS = (3, 7, 11)


@pytest.mark.parametrize("seed", ACCEPTANCE_SEEDS)
def test_acceptance_stays_within_1_deg_from_3_s_after_release(seed: int) -> None:
    run = _pushed_run(seed)
    late = (run.tt > run.released_t_s + 3.0) & (run.tt < run.push_t_s)
    assert late.sum() > 200
    assert np.max(np.abs(run.phi_deg[late])) < 1.0
    settled = run.tt > run.push_t_s + 1.0
    assert np.max(np.abs(run.phi_deg[settled])) < 1.0


@pytest.mark.parametrize("seed", ACCEPTANCE_SEEDS)
def test_acceptance_push_of_1_rad_s_recovers_within_1_s(seed: int) -> None:
    run = _pushed_run(seed)
    assert np.max(np.abs(run.phi_deg[run.tt > run.push_t_s])) > 1.0  # the push did tip it
    assert run.recovery_s() < 1.0  # measured 0.31 s, seed 3 (the paper's robot: 1.266 s)


@pytest.mark.parametrize("seed", ACCEPTANCE_SEEDS)
def test_acceptance_zero_lost_frames(seed: int) -> None:
    run = _pushed_run(seed)
    assert run.lost_frames == 0
    assert run.crc_errors == 0
    assert run.bytes_dropped == 0
    assert run.kf_rms_deg(run.released_t_s, run.tt[-1]) < 0.5  # the Kalman angle tracks


def test_kalman_r_1_beats_r_0_03() -> None:
    """Why the paper chose R = 1: with the library default 0.03 the estimate follows the
    accelerometer, which the body's motion still corrupts (the tangential h phi'' and what
    the low-passed wheel compensation misses): a larger Kalman error and a slower recovery.
    The paper's comparison, so on the paper's cart (the ideal force source)."""
    good = _pushed_run(3, motor_model="ideal_force")
    worse = _pushed_run(3, kf_r=0.03, motor_model="ideal_force")
    window = (good.released_t_s + 0.2, good.push_t_s)
    rms_1 = good.kf_rms_deg(*window)
    rms_003 = worse.kf_rms_deg(worse.released_t_s + 0.2, worse.push_t_s)
    assert rms_003 > 2.5 * rms_1  # measured 0.067 vs 0.019 deg
    assert worse.recovery_s() > 2.0 * good.recovery_s()  # measured 0.56 vs 0.15 s
    assert worse.lost_frames == 0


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
    # With the ideal force source the compensated firmware recovers pushes up to
    # 6 rad/s; a fall needs more, beyond the gyro's 250 deg/s (the Kalman angle
    # lags), and the saturated wheels then reach 5.6 m/s, where the encoder
    # interrupts (~80k/s) overrun the loop first (FAULT OVERRUN, Kalman 24 deg).
    # The DC motor model limits the wheels to the 25GA370's ~1 m/s, and with it
    # the paper's gains do not hold (+2.4 /s, test_loop_model): it falls by itself.
    # --motor-vnl is the ideal force source's back-EMF: the paper's cart, drive_mode 0.
    run = _start(SimConfig(seed=5, tilt_deg=5.0, motor_model="ideal_force", motor_vnl_mps=1.0))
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


def test_with_a_gravity_only_accelerometer_the_compensation_overcorrects() -> None:
    """The firmware's compensation is matched to the real chip: with an idealised chip that
    senses gravity only, it subtracts an acceleration the chip never saw. The design still
    holds within 1 deg, but the push takes ~4x longer than with the real chip's model
    (measured 0.59 s vs 0.15 s; before the compensation, gravity-only was the only way to
    hold: 0.18 s). The Kalman design's assumption against the chip, on the paper's cart."""
    ideal = _pushed_run(3, gravity_only=True, motor_model="ideal_force")
    real = _pushed_run(3, motor_model="ideal_force")
    steady = (ideal.tt > ideal.released_t_s + 1.5) & (ideal.tt < ideal.push_t_s)
    assert np.max(np.abs(ideal.phi_deg[steady])) < 1.0
    assert 2.0 * real.recovery_s() < ideal.recovery_s() < 1.0
