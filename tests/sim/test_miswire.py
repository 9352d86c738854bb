"""A miswired simulated robot: each ``[sim.miswire]`` key changes what the firmware sees.

The probe ELF (``firmware/sim/tests/twi_probe.c``) reads the MPU6050's registers and
drives the L298's pins exactly as the hardware contract says; what comes back is
checked against the mounting table (``protocol.imu_mount``, the one owner of the
24 orientations) and the wheel's turn for the pins' duty.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import serial

from groundstation.errors import SimError
from groundstation.robot import load_robot
from groundstation.sim import SimConfig, SimulatedRobot, TruthSample
from protocol.imu_mount import mount_named

from .conftest import ImuLine, imu_lines, read_lines

pytestmark = pytest.mark.sim

MISWIRED = Path(__file__).resolve().parents[1] / "robots" / "miswired.toml"
ACC_LSB_PER_G = 16384.0  # AFS_SEL = 0, the probe's setting
GYRO_LSB_PER_DPS = 131.0  # FS_SEL = 0
TILT_DEG = -20.0  # forward: the top toward +x
TURN_S = 1.0
DC = SimConfig(motor_model="dc", tilt_deg=0.0, bias_rw_dps=0.0)


def _send(port: serial.Serial, line: str) -> None:
    port.write(line.encode() + b"\n")
    port.flush()


def _now(robot: SimulatedRobot) -> float:
    return float(robot.status()["t"])


def _truth_at(robot: SimulatedRobot, t_min_s: float) -> TruthSample:
    for sample in robot.truth_samples(1000.0, timeout_s=5.0):
        if sample.t_sim_s >= t_min_s:
            robot.stream_truth(0)
            return sample
    raise AssertionError("no truth record")


def _chip(mount: str, robot_frame: tuple[float, float, float, float, float, float]) -> np.ndarray:
    return np.array(mount_named(mount).to_chip(robot_frame))


def _window(samples: list[ImuLine], t0: float, t1: float) -> np.ndarray:
    rows = [[s.ax, s.ay, s.az, s.gx, s.gy, s.gz] for s in samples if t0 <= s.t_s < t1]
    assert len(rows) > 0.4 * (t1 - t0) * 500, (t0, t1, len(rows))
    return np.array(rows, dtype=float)


@pytest.mark.parametrize(
    "mount", ["standard", "x_backward", "upside_down", "y_forward_z_up", "z_backward_x_up"]
)
def test_the_imu_mount_puts_gravity_and_the_pitch_rate_on_the_chip_axes_it_predicts(
    probe_elf: Path, mount: str
) -> None:
    """Held upright, then turned 20 deg forward by hand: gravity and the turn in chip axes."""
    cfg = dataclasses.replace(DC, imu_mount=mount, seed=5)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        assert robot.ready["imu_mount"] == mount_named(mount).code
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        lines = read_lines(port, wall_s=20.0, until_t_s=0.6)
        t0 = float(robot.request(f"hold {TILT_DEG!r} {TURN_S!r}")["t"])
        lines += read_lines(port, wall_s=30.0, until_t_s=t0 + TURN_S + 0.7)
        port.close()
    samples = imu_lines(lines)
    upright = _window(samples, 0.1, 0.6).mean(axis=0)
    tilted = _window(samples, t0 + TURN_S + 0.2, t0 + TURN_S + 0.6).mean(axis=0)
    turn = _window(samples, t0 - 0.1, t0 + TURN_S + 0.2)
    g = ACC_LSB_PER_G
    phi = math.radians(TILT_DEG)
    # At rest the chip measures -gravity, i.e. +1 g up the body: robot (g sin phi, 0, g cos phi).
    expect_upright = _chip(mount, (0.0, 0.0, g, 0.0, 0.0, 0.0))
    expect_tilted = _chip(mount, (g * math.sin(phi), 0.0, g * math.cos(phi), 0.0, 0.0, 0.0))
    np.testing.assert_allclose(upright[:3], expect_upright[:3], atol=40)
    np.testing.assert_allclose(tilted[:3], expect_tilted[:3], atol=40)
    # The gyro: the pitch rate is -phi_dot about robot +y, so the turn integrates to -delta
    # phi (+20 deg) on the chip axis along robot y; the others see only their bias.
    rates_dps = (turn[:, 3:] - upright[3:]) / GYRO_LSB_PER_DPS
    turned_deg = rates_dps.sum(axis=0) * 2e-3  # the probe's samples are 2 ms apart
    expect_turn = _chip(mount, (0.0, 0.0, 0.0, 0.0, -TILT_DEG, 0.0))[3:]
    np.testing.assert_allclose(turned_deg, expect_turn, atol=0.5)


def test_a_bad_imu_mount_is_one_line(probe_elf: Path) -> None:
    with pytest.raises(SimError, match=r"--imu-mount 'x_backwards' is not a mounting"):
        SimulatedRobot(probe_elf, config=dataclasses.replace(DC, imu_mount="x_backwards"))


def _encoder_turn(
    robot: SimulatedRobot, port: serial.Serial, command: str, dt_s: float = 0.3
) -> tuple[int, int, TruthSample]:
    """Counts each encoder moved over dt_s of ``command`` on the lifted wheels, and a truth."""
    _send(port, command)
    _truth_at(robot, _now(robot) + 0.1)  # past the spin-up
    a = robot.status()
    s = _truth_at(robot, a["t"] + dt_s)
    b = robot.status()
    _send(port, "N 0 0")
    _truth_at(robot, _now(robot) + 0.2)  # spun down against the friction
    return b["enc_left"] - a["enc_left"], b["enc_right"] - a["enc_right"], s


@pytest.mark.parametrize(
    "key",
    [
        None,
        "motor_left_reversed",
        "motor_right_reversed",
        "encoder_left_reversed",
        "encoder_right_reversed",
    ],
)
def test_a_reversed_motor_turns_its_wheel_backward_and_a_reversed_encoder_counts_down(
    probe_elf: Path, key: str | None
) -> None:
    """Each wheel alone, forward on the pins, lifted: which way the wheel and the counts go."""
    cfg = DC if key is None else dataclasses.replace(DC, **{key: True})
    motor_sign = [
        -1 if cfg.motor_left_reversed else 1,
        -1 if cfg.motor_right_reversed else 1,
    ]
    enc_sign = [
        -1 if cfg.encoder_left_reversed else 1,
        -1 if cfg.encoder_right_reversed else 1,
    ]
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        assert robot.ready["motor_reversed"] == [int(m < 0) for m in motor_sign]
        assert robot.ready["encoder_reversed"] == [int(e < 0) for e in enc_sign]
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        robot.lift(0.0)
        left = _encoder_turn(robot, port, "N 120 0")
        right = _encoder_turn(robot, port, "N 0 120")
        port.close()
    for wheel, (d_left, d_right, s) in enumerate((left, right)):
        # the pins say forward at 120/255; the truth reports the pins' duty
        assert (s.duty_left, s.duty_right)[wheel] == pytest.approx(120 / 255, rel=1e-4)
        # the driven motor's current (positive drives the wheel forward) has the motor's sign
        current = (s.i_left_a, s.i_right_a)[wheel]
        assert current * motor_sign[wheel] > 0.05
        # lifted, each wheel turns with its own motor: only the driven one's encoder counts,
        # with the motor's sign times the encoder's
        driven, other = (d_left, d_right) if wheel == 0 else (d_right, d_left)
        assert abs(driven) > 100
        assert other == 0
        assert np.sign(driven) == motor_sign[wheel] * enc_sign[wheel]


def test_with_one_motor_reversed_a_forward_drive_on_the_floor_goes_nowhere(
    probe_elf: Path,
) -> None:
    """Both pins forward: the right way round the robot rolls off; left reversed the torques
    cancel (on a real robot it would spin on the spot; the planar model has no yaw)."""
    speeds = {}
    for reversed_left in (False, True):
        cfg = dataclasses.replace(DC, hold=False, motor_left_reversed=reversed_left)
        with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
            port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
            _send(port, "M 150")
            s = _truth_at(robot, _now(robot) + 0.3)
            port.close()
        assert s.duty_left == s.duty_right == pytest.approx(150 / 255, rel=1e-4)
        assert s.i_left_a * s.i_right_a < 0 if reversed_left else s.i_left_a * s.i_right_a > 0
        speeds[reversed_left] = s.x_dot_mps
    assert speeds[False] > 0.1
    assert abs(speeds[True]) < 1e-3


def test_the_ideal_force_source_reverses_a_motor_too(probe_elf: Path) -> None:
    cfg = SimConfig(motor_model="ideal_force", hold=False, tilt_deg=0.0, motor_left_reversed=True)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        _send(port, "N 100 0")
        only_left = _truth_at(robot, _now(robot) + 0.05)
        _send(port, "M 100")
        both = _truth_at(robot, _now(robot) + 0.05)
        port.close()
    assert only_left.u_n == pytest.approx(-0.5 * 100 / 255 * 10.0, rel=1e-3)
    assert only_left.duty_left == pytest.approx(100 / 255, rel=1e-4)
    assert both.u_n == pytest.approx(0.0, abs=1e-9)


def test_a_hand_turns_the_held_body_smoothly_to_a_known_tilt(probe_elf: Path) -> None:
    """``hold DEG S``: a half-cosine from where it is; held there after S; the gyro feels it."""
    with SimulatedRobot(probe_elf, config=DC, fast=True) as robot:
        _truth_at(robot, 0.2)
        t0 = float(robot.request(f"hold {TILT_DEG!r} {TURN_S!r}")["t"])
        mid = _truth_at(robot, t0 + TURN_S / 2)
        end = _truth_at(robot, t0 + TURN_S + 0.3)
        with pytest.raises(SimError, match=r"S must be in \(0, 60\] seconds"):
            robot.request("hold 10 0")
        with pytest.raises(SimError, match="needs the tilt to turn to"):
            robot.hold(over_s=1.0)
    d = math.radians(TILT_DEG)
    tau = (mid.t_sim_s - t0) / TURN_S
    assert mid.held
    assert mid.phi_rad == pytest.approx(d * (1 - math.cos(math.pi * tau)) / 2, abs=1e-6)
    assert mid.phi_dot_rps == pytest.approx(
        d * math.pi / (2 * TURN_S) * math.sin(math.pi * tau), rel=1e-4
    )
    assert end.held
    assert (end.phi_rad, end.phi_dot_rps) == (pytest.approx(d, rel=1e-6), 0.0)  # 7 digits
    assert (end.x_m, end.x_dot_mps) == (0.0, 0.0)


def test_a_lifted_body_is_tilted_with_its_wheels_and_a_wheel_spins_there(
    probe_elf: Path,
) -> None:
    """``lift DEG S``: the wheels go with the body (no counts); then one spins on its own."""
    with SimulatedRobot(probe_elf, config=DC, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        _truth_at(robot, 0.2)
        before = robot.status()
        t0 = float(robot.request(f"lift {TILT_DEG!r} {TURN_S!r}")["t"])
        tilted = _truth_at(robot, t0 + TURN_S + 0.1)
        after = robot.status()
        d_left, _, spinning = _encoder_turn(robot, port, "N 120 0")
        port.close()
    assert tilted.lifted
    assert tilted.phi_rad == pytest.approx(math.radians(TILT_DEG), rel=1e-6)
    assert (after["enc_left"], after["enc_right"]) == (before["enc_left"], before["enc_right"])
    assert d_left > 100
    assert spinning.lifted
    assert spinning.phi_rad == pytest.approx(math.radians(TILT_DEG), rel=1e-6)


def test_the_robot_files_miswire_table_reaches_the_harness(probe_elf: Path) -> None:
    robot_file = load_robot(MISWIRED)
    cfg = SimConfig.from_robot(robot_file, hold=True, tilt_deg=0.0)
    assert (cfg.motor_left_reversed, cfg.imu_mount) == (True, "x_backward")
    assert not (cfg.motor_right_reversed or cfg.encoder_left_reversed)
    assert not cfg.encoder_right_reversed
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        ready = robot.ready
    assert ready["imu_mount"] == mount_named("x_backward").code
    assert ready["motor_reversed"] == [1, 0]
    assert ready["encoder_reversed"] == [0, 0]
    # and the paper's robot is wired right
    paper = SimConfig.from_robot(load_robot())
    assert paper.imu_mount == "standard"
    assert "--motor-left-reversed" not in paper.args()


@pytest.mark.parametrize(
    "key", [None, "motor_left_reversed", "encoder_left_reversed", "motor_right_reversed"]
)
def test_guided_on_the_floor_a_wheel_rolls_the_robot_its_way_and_the_chip_feels_it(
    probe_elf: Path, key: str | None
) -> None:
    """``guide``: the pitch held by hand, the wheels on the floor. The roll's direction
    (felt by the accelerometer) is the motor's, the count's sign the motor's times the
    encoder's: the two mistakes that look alike on a lifted wheel are told apart."""
    cfg = DC if key is None else dataclasses.replace(DC, **{key: True})
    motor = -1 if cfg.motor_left_reversed else 1
    encoder = -1 if cfg.encoder_left_reversed else 1
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        robot.guide(0.0)
        start = robot.status()
        lines = read_lines(port, wall_s=20.0, until_t_s=start["t"] + 0.2)
        t_drive = _now(robot)
        _send(port, "N 120 0")  # the left wheel alone, forward on the pins
        lines += read_lines(port, wall_s=20.0, until_t_s=t_drive + 0.3)
        s = _truth_at(robot, _now(robot))
        _send(port, "N 0 0")
        rest = _truth_at(robot, _now(robot) + 0.5)  # the gearboxes' friction stops the roll
        end = robot.status()
        port.close()
    assert rest.x_dot_mps == pytest.approx(0.0, abs=1e-12)
    assert s.guided
    assert not (s.held or s.lifted or s.fallen)
    assert s.phi_rad == 0.0  # the hand holds the pitch
    assert s.x_dot_mps * motor > 0.05
    samples = imu_lines(lines)
    still = _window(samples, start["t"] + 0.05, t_drive)[:, 0].mean()
    rolling = _window(samples, t_drive + 0.02, t_drive + 0.1)[:, 0].mean()
    assert abs(still) < 40
    assert rolling * motor > 0.1 * ACC_LSB_PER_G  # x'' along chip X: > 0.1 g the motor's way
    # the encoders count the roll, x / r turns of the wheel, each with its own sign
    counts = rest.x_m / (2 * math.pi * cfg.wheel_radius_m) * cfg.enc_cpr
    d_left = end["enc_left"] - start["enc_left"]
    d_right = end["enc_right"] - start["enc_right"]
    assert d_left == pytest.approx(encoder * counts, abs=3)
    assert d_right == pytest.approx(counts, abs=3)
    # the motors drove and it is still guided: the hand does not let go
    assert end["guided"] == 1


def test_lifted_each_wheel_turns_on_its_own_motor(probe_elf: Path) -> None:
    """On a stand one motor turns one wheel; two opposite drives spin them opposite, alike."""
    with SimulatedRobot(probe_elf, config=DC, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        robot.lift(0.0)
        _send(port, "N 255 0")
        _truth_at(robot, _now(robot) + 0.3)  # ~10 time constants of one wheel
        a = robot.status()
        one = _truth_at(robot, a["t"] + 0.5)
        b = robot.status()
        _send(port, "N 255 -255")
        _truth_at(robot, _now(robot) + 0.3)
        c = robot.status()
        both = _truth_at(robot, c["t"] + 0.5)
        d = robot.status()
        robot.release()
        down = _truth_at(robot, _now(robot) + 0.01)
        port.close()
    cpr = DC.enc_cpr

    def rps(x: dict[str, float], y: dict[str, float], side: str) -> float:
        return (y[f"enc_{side}"] - x[f"enc_{side}"]) / cpr * 2 * math.pi / (y["t"] - x["t"])

    assert rps(a, b, "left") > 20.0  # near the no-load 23.3 rad/s
    assert rps(a, b, "right") == 0.0
    assert one.i_right_a == 0.0  # coasting: no current
    assert rps(c, d, "left") == pytest.approx(-rps(c, d, "right"), rel=5e-3)
    assert both.i_left_a == pytest.approx(-both.i_right_a, rel=1e-3)
    assert not down.lifted
