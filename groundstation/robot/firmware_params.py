"""The firmware parameter set a robot file implies, and what a robot reports against it.

The robot file says what the robot *is* (masses, wheels, motors, battery,
encoders) and how it should be balanced (the LQR weights); the firmware holds
the same facts as parameters (``spec.PARAM_FIELDS``). This module is the one
mapping between the two: :func:`params_for_robot` builds the set to send (the
simulator gets it before it is armed), and :func:`robot_differences` lists the
drive and geometry parameters of a real robot that disagree with its file,
so the station can say so without changing anything the user did not Apply.
:func:`wiring_fields` and :func:`wiring_of` are the one mapping between a robot
file's ``[wiring]`` (how the IMU is mounted, which leads and encoders are
reversed, whether bring-up confirmed it) and the firmware's ``imu_mount`` /
``wiring_reversed`` / ``wiring_confirmed`` parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import msgspec
import numpy as np

from groundstation.design.lqr import LqrDesign
from groundstation.robot._types import Robot, Wiring
from protocol.imu_mount import MOUNTS_BY_CODE, mount_named
from protocol.messages import Params
from protocol.spec import PARAM_FIELDS, WiringFlag

__all__ = [
    "DRIVE_MODE_DC",
    "DRIVE_MODE_FORCE",
    "ParamDifference",
    "params_for_robot",
    "robot_differences",
    "robot_fields",
    "wiring_fields",
    "wiring_of",
]

DriveKind = Literal["dc", "ideal_force"]

DRIVE_MODE_FORCE = 0
"""``drive_mode`` of a force source: duty = u / u_max (the ideal-force simulator)."""
DRIVE_MODE_DC = 1
"""``drive_mode`` of DC gear motors behind an H-bridge: the firmware inverts the motor model."""

_UNITS = {p.name: p.unit for p in PARAM_FIELDS}


_REVERSED_FLAGS = (
    ("motor_left_reversed", WiringFlag.MOTOR_LEFT),
    ("motor_right_reversed", WiringFlag.MOTOR_RIGHT),
    ("encoder_left_reversed", WiringFlag.ENCODER_LEFT),
    ("encoder_right_reversed", WiringFlag.ENCODER_RIGHT),
)
"""Each ``[wiring]`` reversal flag and its ``wiring_reversed`` bit."""


def wiring_fields(wiring: Wiring) -> dict[str, int]:
    """The firmware's ``imu_mount`` and ``wiring_reversed`` for a robot file's ``[wiring]``.

    ``wiring_confirmed`` is not among them: :func:`params_for_robot` sets it from
    ``wiring.confirmed`` (a file that was never brought up confirms nothing).
    """
    return {
        "imu_mount": mount_named(wiring.imu_mount).code,
        "wiring_reversed": sum(int(bit) for name, bit in _REVERSED_FLAGS if getattr(wiring, name)),
    }


def wiring_of(params: Params) -> Wiring:
    """The wiring a parameter set (a robot's PARAM_ACK) carries, as a ``[wiring]`` table."""
    flags = {name: bool(params.wiring_reversed & bit) for name, bit in _REVERSED_FLAGS}
    return Wiring(
        imu_mount=MOUNTS_BY_CODE[params.imu_mount].name,
        confirmed=bool(params.wiring_confirmed),
        **flags,
    )


def robot_fields(robot: Robot) -> dict[str, float]:
    """The PARAMS fields the robot file decides (geometry, drive, battery, limits, wiring).

    Gains, weights and Kalman settings are not among them: those are tuning,
    which the design and the user own.
    """
    motor = robot.motor
    return {
        "u_max": robot.control.u_max_n,
        "tilt_cutoff_deg": robot.control.tilt_cutoff_deg,
        "wheel_radius_m": robot.base.wheel_radius_m,
        "loop_hz": robot.control.loop_hz,
        "enc_cpr": robot.encoder.counts_per_rev,
        "motor_r_ohm": motor.resistance_ohm,
        "motor_kt_nm_per_a": motor.torque_constant_n_m_per_a,
        "gear_ratio": motor.gear_ratio,
        "gear_eff": motor.gear_efficiency,
        "motor_friction_nm": motor.coulomb_friction_n_m,
        "batt_v": robot.battery.voltage_v,
        "batt_divider": robot.battery.divider_ratio,
        "drive_drop_v": robot.driver.drop_v,
        **wiring_fields(robot.wiring),
    }


def params_for_robot(
    robot: Robot,
    design: LqrDesign,
    *,
    drive: DriveKind = "dc",
    base: Params | None = None,
) -> Params:
    """The parameter set that runs ``robot`` with ``design``'s gains.

    Parameters
    ----------
    robot
        A loaded robot file.
    design
        The LQR design to run (its gains and weights; 2 states leave the x terms 0).
    drive
        ``"dc"``: the firmware drives DC motors through their model; ``"ideal_force"``:
        the duty is u / u_max, for the simulator's exact force source.
    base
        Values of the fields neither the file nor the design decides (the Kalman
        settings, the arm window); default: the firmware's defaults.

    Returns
    -------
    Params
        Rounded to f32 like every set on the wire.

    Notes
    -----
    The file's ``[wiring]`` is always sent (its mounting and reversals; absent: the
    contract's). ``wiring_confirmed`` becomes 1 when the file says bring-up confirmed
    it, else it stays ``base``'s: the defaults' 1 for the simulated robot, which is built
    as the contract says, a real robot's own 0 until its wiring was checked.

    """
    # The weight on each state sits beside its gain: k_phi's weight is q_phi.
    weights = {
        "q_" + g.removeprefix("k_"): q for g, q in zip(design.gain_fields, design.q, strict=True)
    }
    values: dict[str, float] = {
        **robot_fields(robot),
        **design.gains,
        "q_x": weights.get("q_x", 0.0),
        "q_xdot": weights.get("q_xdot", 0.0),
        "q_phi": weights["q_phi"],
        "q_phidot": weights["q_phidot"],
        "r": design.r,
        "drive_mode": DRIVE_MODE_DC if drive == "dc" else DRIVE_MODE_FORCE,
    }
    start = base if base is not None else Params.defaults()
    if robot.wiring.confirmed:
        values["wiring_confirmed"] = 1
    wire = {p.name: p.wire_type for p in PARAM_FIELDS}
    rounded = {
        name: float(np.float32(value)) if wire[name] == "f32" else int(value)
        for name, value in values.items()
    }
    return msgspec.structs.replace(start, **rounded)


@dataclass(frozen=True, slots=True)
class ParamDifference:
    """A parameter the robot reports that its robot file says otherwise."""

    field: str
    robot_value: float
    file_value: float

    def line(self) -> str:
        """One line for the log: ``gear_ratio: robot 30, file 34``."""
        unit = _UNITS.get(self.field, "")
        unit = "" if unit in {"", "-"} else f" {unit}"
        return f"{self.field}: robot {self.robot_value:.6g}{unit}, file {self.file_value:.6g}{unit}"


def robot_differences(reported: Params, robot: Robot) -> tuple[ParamDifference, ...]:
    """The robot-file fields on which ``reported`` (a robot's PARAM_ACK) disagrees.

    Values are compared as f32, the way the robot stores them, with a relative
    tolerance of 1e-6 (a file's 0.0107 arrives as 0.010700000450015068).
    """
    out = []
    for name, want in robot_fields(robot).items():
        got = float(getattr(reported, name))
        if not math.isclose(got, float(want), rel_tol=1e-6, abs_tol=1e-9):
            out.append(ParamDifference(name, got, float(want)))
    return tuple(out)
