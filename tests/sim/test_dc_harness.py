"""The DC-motor robot through the whole harness: the probe ELF's pins in, truth, encoders, ADC1 out.

The probe (``firmware/sim/tests/twi_probe.c``) drives the L298 pins as the hardware
contract says (``M``, ``N``, ``B``) and reads ADC1 against AVcc (``A``); what comes out
is checked against the motor and battery equations solved here.
"""

from __future__ import annotations

import ctypes
import dataclasses
import itertools
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial
from scipy.optimize import brentq

from groundstation.errors import SimError
from groundstation.robot import load_robot
from groundstation.sim import SimConfig, SimulatedRobot, TruthSample
from tests.sim import simphys as sp

pytestmark = pytest.mark.sim

DC = SimConfig(motor_model="dc", hold=True, tilt_deg=5.0)


def _wait_truth(robot: SimulatedRobot, t_min_s: float, rate_hz: float = 1000.0) -> TruthSample:
    for sample in robot.truth_samples(rate_hz, timeout_s=5.0):
        if sample.t_sim_s >= t_min_s:
            robot.stream_truth(0)
            return sample
    raise AssertionError("no truth record")


def _now(robot: SimulatedRobot) -> float:
    return float(robot.status()["t"])


def _settle(robot: SimulatedRobot, dt_s: float) -> TruthSample:
    return _wait_truth(robot, _now(robot) + dt_s)


def _send(port: serial.Serial, line: str) -> None:
    port.write(line.encode() + b"\n")
    port.flush()


def _adc_counts(port: serial.Serial) -> int:
    port.reset_input_buffer()
    _send(port, "A")
    deadline = time.monotonic() + 10.0
    buf = b""
    while time.monotonic() < deadline:
        buf += port.read(4096)
        for line in buf.split(b"\n"):
            parts = line.split()
            if len(parts) == 2 and parts[0] == b"A" and parts[1].isdigit():
                return int(parts[1])
    raise AssertionError("no A line from the probe")


def _drive(cfg: SimConfig, duty: float, w_rel_rps: float, n_driven: int = 2) -> tuple[float, float]:
    """(i, V_t) of the L298 model for ``n_driven`` wheels at the same duty, solved here."""

    def residual(i: float) -> float:
        v_t = cfg.batt_v - cfg.batt_r_ohm * n_driven * duty * i
        drop = cfg.drop_v + cfg.drop_v_per_a * max(0.0, abs(i) - 1.0)
        return (
            cfg.motor_r_ohm * i
            + cfg.motor_kt_nm_per_a * cfg.gear_ratio * w_rel_rps
            - duty * (v_t - drop)
        )

    i = brentq(residual, -20.0, 20.0, xtol=1e-12)
    return i, cfg.batt_v - cfg.batt_r_ohm * n_driven * duty * i


@pytest.fixture
def probe_dc(probe_elf: Path) -> Iterator[tuple[SimulatedRobot, serial.Serial]]:
    with SimulatedRobot(probe_elf, config=DC, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        try:
            yield robot, port
        finally:
            port.close()


def test_ideal_force_reports_no_current_and_the_open_circuit_battery(probe_elf: Path) -> None:
    cfg = SimConfig(motor_model="ideal_force", hold=False, tilt_deg=1.0)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        assert robot.ready["motor_model"] == "ideal_force"
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        _send(port, "M 100")
        s = _settle(robot, 0.2)
        counts = _adc_counts(port)
        port.close()
        with pytest.raises(SimError, match="lift needs --motor-model dc"):
            robot.lift()
    assert s.u_n == pytest.approx(100 / 255 * 10.0, rel=1e-3)
    assert s.u_delivered_n == s.u_n
    assert (s.i_left_a, s.i_right_a) == (0.0, 0.0)
    assert s.v_batt_v == pytest.approx(11.1)
    assert s.duty_left == pytest.approx(100 / 255, rel=1e-4)
    assert counts == math.floor(11.1 / 4.0 / 5.0 * 1024)  # 568


def test_held_until_the_motors_drive_then_the_currents_follow_the_motor_model(
    probe_dc: tuple[SimulatedRobot, serial.Serial],
) -> None:
    robot, port = probe_dc
    assert robot.ready["motor_model"] == "dc"
    held = _settle(robot, 0.2)
    assert held.held
    assert (held.u_n, held.u_delivered_n, held.i_left_a) == (0.0, 0.0, 0.0)
    assert held.v_batt_v == pytest.approx(DC.batt_v)
    _send(port, "M 150")
    robot.wait_event("released", timeout_s=10)
    s = _settle(robot, 0.05)
    duty = 150 / 255
    assert s.duty_left == pytest.approx(duty, rel=1e-4)
    assert s.duty_right == pytest.approx(duty, rel=1e-4)
    # the wheels' speed relative to the body, from the truth's state
    w_rel = s.x_dot_mps / DC.wheel_radius_m + s.phi_dot_rps
    assert w_rel > 1.0  # spinning up
    i, v_t = _drive(DC, duty, w_rel)
    assert s.i_left_a == pytest.approx(i, rel=2e-3)
    assert s.i_right_a == pytest.approx(i, rel=2e-3)
    assert s.v_batt_v == pytest.approx(v_t, rel=1e-4)
    # u: both motors' torque at the wheels / r; u_delivered: less the shaft friction
    eta_g = DC.gear_eff * DC.gear_ratio
    u_motor = eta_g * DC.motor_kt_nm_per_a * 2 * i / DC.wheel_radius_m
    assert s.u_n == pytest.approx(u_motor, rel=3e-3)
    friction = eta_g * 2 * (DC.motor_coulomb_nm + DC.motor_viscous_nms * DC.gear_ratio * w_rel)
    assert s.u_delivered_n == pytest.approx(u_motor - friction / DC.wheel_radius_m, rel=3e-3)
    # a forward drive leans the body back (the motors' reaction) and rolls the robot forward
    assert s.phi_rad > math.radians(5.0)
    assert s.x_dot_mps > 0.0


def test_each_wheel_has_its_own_duty_and_current(
    probe_dc: tuple[SimulatedRobot, serial.Serial],
) -> None:
    robot, port = probe_dc
    robot.lift()
    _send(port, "N 120 -60")
    s = _settle(robot, 0.02)
    assert s.lifted
    assert s.duty_left == pytest.approx(120 / 255, rel=1e-4)
    assert s.duty_right == pytest.approx(-60 / 255, rel=1e-4)
    assert s.i_left_a > 0.0 > s.i_right_a
    _send(port, "B 255")
    braking = _settle(robot, 0.02)
    assert (braking.duty_left, braking.duty_right) == (0.0, 0.0)
    assert braking.v_batt_v == pytest.approx(DC.batt_v)  # a shorted motor draws nothing


def _wheel_rps(robot: SimulatedRobot, cpr: int, dt_s: float) -> float:
    a = robot.status()
    time.sleep(0.0)
    t_end = a["t"] + dt_s
    while (b := robot.status())["t"] < t_end:
        time.sleep(0.01)
    return (b["enc_left"] - a["enc_left"]) / cpr * 2 * math.pi / (b["t"] - a["t"])


def _no_load_rps(cfg: SimConfig, duty: float) -> float:
    """A lifted wheel's steady speed: k_t i = Coulomb + viscous at the shaft."""

    def residual(w: float) -> float:
        i, _ = _drive(cfg, duty, w)
        return (
            cfg.motor_kt_nm_per_a * i
            - cfg.motor_coulomb_nm
            - cfg.motor_viscous_nms * (cfg.gear_ratio * w)
        )

    return float(brentq(residual, 0.0, 60.0, xtol=1e-12))


def test_a_lifted_wheel_stays_still_below_the_friction_and_reaches_the_no_load_speed(
    probe_dc: tuple[SimulatedRobot, serial.Serial],
) -> None:
    robot, port = probe_dc
    robot.lift(0.0)
    # breakaway duty: the stall torque equals the Coulomb friction (~18/255 here)
    _send(port, "M 12")
    _settle(robot, 0.1)
    before = robot.status()
    s = _settle(robot, 0.5)
    after = robot.status()
    assert s.lifted
    assert s.i_left_a > 0.0  # current flows, the wheel does not turn
    assert after["enc_left"] == before["enc_left"]
    assert after["enc_right"] == before["enc_right"]
    _send(port, "M 255")
    _settle(robot, 0.6)  # the lifted wheels' time constant is ~25 ms
    rps = _wheel_rps(robot, DC.enc_cpr, 1.0)
    assert rps == pytest.approx(_no_load_rps(DC, 1.0), rel=5e-3)
    # the body stays in the hand: nothing moves but the wheels
    s = _settle(robot, 0.01)
    assert (s.x_m, s.x_dot_mps, s.phi_dot_rps) == (0.0, 0.0, 0.0)
    # put down, the wheels stop at once and the robot drives off
    robot.release()
    s = _settle(robot, 0.05)
    assert not s.lifted
    assert s.x_dot_mps > 0.0


def test_the_battery_sags_under_current_and_adc1_reads_it_through_the_divider(
    probe_elf: Path,
) -> None:
    cfg = dataclasses.replace(DC, batt_r_ohm=2.0)  # a weak battery: the sag is many counts
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        rest = _adc_counts(port)
        robot.lift(0.0)
        _send(port, "M 255")
        _settle(robot, 0.5)
        loaded = _settle(robot, 0.01)
        counts = _adc_counts(port)
        after = _settle(robot, 0.01)
        port.close()
    assert rest == math.floor(cfg.batt_v / cfg.batt_divider / 5.0 * 1024)
    i = loaded.i_left_a + loaded.i_right_a
    assert i > 0.2
    assert loaded.v_batt_v == pytest.approx(cfg.batt_v - cfg.batt_r_ohm * i, rel=1e-4)
    # the chip's count of V_t / divider against AVcc = 5 V (steady: the same before and after)
    expect = {
        math.floor(v / cfg.batt_divider / 5.0 * 1024) for v in (loaded.v_batt_v, after.v_batt_v)
    }
    assert counts in expect
    assert counts < rest


def test_no_divider_reads_zero(probe_elf: Path) -> None:
    cfg = dataclasses.replace(DC, batt_divider=0.0)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        counts = _adc_counts(port)
        port.close()
    assert counts == 0


def test_motors_off_the_gearboxes_hold_the_wheels_and_the_robot_falls_whole(
    probe_elf: Path,
) -> None:
    cfg = dataclasses.replace(DC, hold=False, tilt_deg=2.0)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        first = _settle(robot, 0.01)
        enc0 = robot.status()["enc_left"]
        robot.wait_event("fallen", timeout_s=20)
        enc1 = robot.status()["enc_left"]
        last = _settle(robot, 0.01)
    assert last.fallen
    assert last.x_m < first.x_m  # rolled backward with the body
    assert abs(enc1 - enc0) <= 1  # the wheels never turned relative to the body
    assert (last.i_left_a, last.u_n) == (0.0, 0.0)


def test_a_bad_robot_option_is_one_line(probe_elf: Path) -> None:
    with pytest.raises(SimError, match=r"--gear-eff must be in \(0, 1\], not 1.5"):
        SimulatedRobot(probe_elf, config=dataclasses.replace(DC, gear_eff=1.5), fast=True)
    with pytest.raises(SimError, match=r"--mass-body must be > 0, not -0\.1"):
        SimulatedRobot(probe_elf, config=dataclasses.replace(DC, mass_body_kg=-0.1), fast=True)
    with pytest.raises(SimError, match="--motor-vnl is the ideal force source's back-EMF"):
        SimulatedRobot(probe_elf, config=dataclasses.replace(DC, motor_vnl_mps=1.0), fast=True)


def test_the_imu_is_given_the_wheeled_robots_true_accelerations(
    probe_dc: tuple[SimulatedRobot, serial.Serial],
) -> None:
    """x'' and phi'' by central differences of the truth's speeds, into the chip's kinematics."""
    robot, port = probe_dc
    _send(port, "M 200")
    robot.wait_event("released", timeout_s=10)
    t0 = _now(robot)
    samples: list[TruthSample] = []
    for s in robot.truth_samples(1000.0, timeout_s=5.0):
        if s.t_sim_s > t0 + 0.02:
            samples.append(s)
        if len(samples) >= 60:
            break
    robot.stream_truth(0)
    g, h = 9.8, DC.l_imu_m
    checked = 0
    for prev, s, nxt in zip(samples, samples[1:], samples[2:], strict=False):
        dt = nxt.t_sim_s - prev.t_sim_s
        if abs(dt - 2e-3) > 1e-6:
            continue  # a record lost to the stream: no difference across the gap
        x_ddot = (nxt.x_dot_mps - prev.x_dot_mps) / dt
        phi_ddot = (nxt.phi_dot_rps - prev.phi_dot_rps) / dt
        assert s.x_ddot_mps2 == pytest.approx(x_ddot, rel=2e-3, abs=1e-3)
        phi, w2 = s.phi_rad, s.phi_dot_rps**2
        fx = s.x_ddot_mps2 - h * (phi_ddot * math.cos(phi) - w2 * math.sin(phi))
        fz = g - h * (phi_ddot * math.sin(phi) + w2 * math.cos(phi))
        ax = fx * math.cos(phi) + fz * math.sin(phi)
        az = -fx * math.sin(phi) + fz * math.cos(phi)
        assert s.acc_angle_deg == pytest.approx(math.degrees(math.atan2(ax, az)), abs=0.02)
        checked += 1
    assert checked > 40
    # the wheels accelerate the robot hard: the accelerometer's angle is far from the tilt
    assert abs(samples[0].acc_angle_deg - math.degrees(samples[0].phi_rad)) > 5.0


def test_push_reset_and_tilt_act_on_the_wheeled_robot(probe_elf: Path) -> None:
    cfg = dataclasses.replace(DC, hold=False, tilt_deg=0.0)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        reply = robot.request("push 1.0")
        # upright at rest (an equilibrium): phi_dot is exactly the impulse
        assert reply["phi_dot"] == pytest.approx(1.0, abs=1e-9)
        # the push turned the wheels relative to the body; the gearboxes' friction stops that
        # within a few ms (the relative speed's inertia is the rotors' ~1e-3 kg m^2 at the wheel)
        after = _settle(robot, 0.05)
        w_rel = after.x_dot_mps / cfg.wheel_radius_m + after.phi_dot_rps
        assert w_rel == pytest.approx(0.0, abs=1e-5)  # zero to the truth's 7 digits
        assert after.phi_dot_rps > 0.5  # the body, locked to the wheels, still swings back
        robot.lift(10.0)
        lifted = _settle(robot, 0.01)
        assert lifted.lifted
        assert lifted.phi_rad == pytest.approx(math.radians(10.0))
        with pytest.raises(SimError, match="push while lifted"):
            robot.push(1.0)
        robot.set_tilt(3.0)
        t_reset = float(robot.request("reset")["t"])
        back = _wait_truth(robot, t_reset)
    # put back on the floor at the set tilt (not held: the config's hold is off), falling again;
    # the simulator runs on while the truth stream starts, so the body has fallen for dt by the
    # first record, at most as fast as the upright's unstable pole (a21 = 29 1/s^2, bounded by 40)
    dt = back.t_sim_s - t_reset
    assert 0.0 <= dt < 0.5
    tilt = math.radians(3.0)
    assert not back.lifted
    assert not back.held
    assert tilt - math.radians(0.05) <= back.phi_rad
    assert back.phi_rad <= tilt * math.cosh(math.sqrt(40.0) * dt) + math.radians(0.05)
    assert abs(back.x_m) < 1e-4 + 0.5 * 9.81 * dt**2  # from x = 0, however it rolls meanwhile


def test_ideal_force_runs_plant_c_step_for_step(probe_elf: Path) -> None:
    """The harness's ideal_force plant is plant.c's cart, unchanged: the same RK4 steps."""
    cfg = SimConfig(motor_model="ideal_force", hold=False, tilt_deg=2.0)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        truth = list(itertools.islice(robot.truth_samples(1000.0, timeout_s=5.0), 400))
    lib = sp.lib()
    plant = sp.Plant()
    params = lib.plant_default_params()
    s0 = sp.state(phi_rad=math.radians(2.0))
    lib.plant_init(ctypes.byref(plant), ctypes.byref(params), ctypes.byref(s0))
    steps = 0
    for s in truth:
        while steps < round(s.t_sim_s * 1000.0):
            lib.plant_step(ctypes.byref(plant), 0.0, 1e-3)
            steps += 1
        # the truth prints 7 significant digits
        assert s.phi_rad == pytest.approx(plant.s.phi_rad, rel=1e-6)
        assert s.x_m == pytest.approx(plant.s.x_m, rel=1e-6, abs=1e-12)
    assert len(truth) == 400
    assert truth[-1].phi_rad > math.radians(4.0)  # well away from the start: a real trajectory


@pytest.mark.parametrize("name", ["paper.toml", "heavy_tall.toml", "lipo_2s.toml"])
def test_every_robot_file_starts_the_simulator(probe_elf: Path, name: str) -> None:
    root = Path(__file__).resolve().parents[2]
    path = root / ("groundstation/robots" if name == "paper.toml" else "tests/robots") / name
    robot_file = load_robot(path)
    cfg = SimConfig.from_robot(robot_file, motor_model="dc", hold=False, tilt_deg=0.0)
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        counts = _adc_counts(port)
        port.close()
        s = _settle(robot, 0.01)
    assert s.v_batt_v == pytest.approx(robot_file.battery.voltage_v)
    divider = robot_file.battery.divider_ratio
    expected = math.floor(robot_file.battery.voltage_v / divider / 5.0 * 1024) if divider else 0
    assert counts == min(expected, 1023)
