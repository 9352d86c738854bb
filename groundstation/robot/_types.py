"""The robot file's value objects: one frozen dataclass per TOML table.

Attribute names are exactly the file's table and key names
(``robot.body.mass_kg`` is ``[body] mass_kg``), so the file, the code and the
recordings speak one vocabulary. Each field's metadata holds the rule its value
must satisfy (:class:`Range`); the loader reads the rules from here, so the
schema is written once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.imu_mount import MOUNTS, STANDARD

__all__ = [
    "Base",
    "Battery",
    "Body",
    "Control",
    "Driver",
    "Encoder",
    "Imu",
    "Miswire",
    "Motor",
    "Range",
    "Robot",
    "Sim",
    "Wiring",
]


@dataclass(frozen=True, slots=True)
class Range:
    """An interval a value must lie in; ``None`` is unbounded on that side.

    Parameters
    ----------
    lo, hi : float or None
        The bounds.
    lo_open, hi_open : bool
        Whether the bound itself is excluded (``(0, 1]``: ``lo_open=True``).

    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the interval."""
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return not (self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi))

    def describe(self) -> str:
        """The rule in words: ``"> 0"``, ``"in (0, 1]"``."""
        if self.hi is None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.lo is None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return (
            f"in {'(' if self.lo_open else '['}{self.lo:g}, "
            f"{self.hi:g}{')' if self.hi_open else ']'}"
        )


POSITIVE = Range(lo=0.0, lo_open=True)
NON_NEGATIVE = Range(lo=0.0)
FRACTION = Range(lo=0.0, hi=1.0, lo_open=True)
AT_LEAST_ONE = Range(lo=1.0)
ANY = Range()


def _rule(rule: Range) -> Any:
    """A required field whose metadata holds the rule its value must satisfy."""
    return field(metadata={"rule": rule})


MOUNT_NAMES: tuple[str, ...] = tuple(m.name for m in MOUNTS)
"""The names ``imu_mount`` takes: :mod:`protocol.imu_mount`'s table."""


def _flag() -> Any:
    """An optional boolean key, false when absent."""
    return field(default=False)


def _mount() -> Any:
    """An optional IMU mounting name, the standard mounting when absent."""
    return field(
        default=STANDARD.name, metadata={"choices": MOUNT_NAMES, "what": "an IMU mounting"}
    )


@dataclass(frozen=True, slots=True)
class Body:
    """``[body]``: everything above the axle, the pendulum."""

    mass_kg: float = _rule(POSITIVE)  # the body's mass m, kg
    com_height_m: float = _rule(POSITIVE)  # axle to the body's centre of mass l, m
    inertia_kg_m2: float = _rule(POSITIVE)  # the body's pitch inertia I about its centre of mass
    imu_height_m: float = _rule(NON_NEGATIVE)  # axle to the IMU chip, m
    width_m: float = _rule(POSITIVE)  # across the wheels' inner faces, m (3D view)
    height_m: float = _rule(POSITIVE)  # axle to the top of the body L, m


@dataclass(frozen=True, slots=True)
class Base:
    """``[base]``: wheels, motors and axle, what rolls."""

    mass_kg: float = _rule(POSITIVE)  # the base's mass M, kg
    wheel_radius_m: float = _rule(POSITIVE)  # wheel radius r, m
    friction_n_s_per_m: float = _rule(NON_NEGATIVE)  # viscous rolling friction b, N s/m
    wheel_inertia_kg_m2: float = _rule(NON_NEGATIVE)  # both wheels about the axle J_w


@dataclass(frozen=True, slots=True)
class Motor:
    """``[motor]``: one of the two identical gear motors."""

    gear_ratio: float = _rule(AT_LEAST_ONE)  # G, motor turns per wheel turn
    rotor_inertia_kg_m2: float = _rule(NON_NEGATIVE)  # J_r, the rotor alone
    resistance_ohm: float = _rule(POSITIVE)  # armature resistance R_a
    torque_constant_n_m_per_a: float = _rule(POSITIVE)  # k_t = k_e
    gear_efficiency: float = _rule(FRACTION)  # gearbox efficiency eta
    coulomb_friction_n_m: float = _rule(NON_NEGATIVE)  # Coulomb friction at the motor shaft
    viscous_friction_n_m_s_per_rad: float = _rule(NON_NEGATIVE)  # viscous friction at the shaft


@dataclass(frozen=True, slots=True)
class Driver:
    """``[driver]``: the H-bridge."""

    drop_v: float = _rule(NON_NEGATIVE)  # saturation drop at up to 1 A, V
    drop_v_per_a: float = _rule(NON_NEGATIVE)  # the drop's growth above 1 A, V/A
    pwm_hz: int = _rule(POSITIVE)  # PWM frequency, Hz


@dataclass(frozen=True, slots=True)
class Battery:
    """``[battery]``: the motors' supply."""

    voltage_v: float = _rule(POSITIVE)  # open-circuit voltage, V
    internal_resistance_ohm: float = _rule(NON_NEGATIVE)  # internal resistance with leads
    divider_ratio: float = _rule(NON_NEGATIVE)  # V_batt / V_pin into ADC1; 0: none wired


@dataclass(frozen=True, slots=True)
class Encoder:
    """``[encoder]``: the wheels' quadrature encoders."""

    counts_per_rev: int = _rule(POSITIVE)  # counts per wheel turn


@dataclass(frozen=True, slots=True)
class Imu:
    """``[imu]``: the inertial sensor's noise densities."""

    accel_noise_ug_per_rt_hz: float = _rule(NON_NEGATIVE)  # accelerometer noise density
    gyro_noise_mdps_per_rt_hz: float = _rule(NON_NEGATIVE)  # gyro noise density


@dataclass(frozen=True, slots=True)
class Control:
    """``[control]``: the LQR weights and the firmware's loop limits."""

    q11: float = _rule(NON_NEGATIVE)  # LQR weight on phi
    q22: float = _rule(NON_NEGATIVE)  # LQR weight on phi_dot
    r: float = _rule(POSITIVE)  # LQR weight on u
    q_x: float = _rule(NON_NEGATIVE)  # LQR weight on x (0: no position hold)
    q_xdot: float = _rule(NON_NEGATIVE)  # LQR weight on x_dot
    loop_hz: int = _rule(POSITIVE)  # the control loop's rate, Hz
    u_max_n: float = _rule(POSITIVE)  # the firmware's saturation of u, N
    tilt_cutoff_deg: float = _rule(Range(lo=0.0, hi=90.0, lo_open=True, hi_open=True))


@dataclass(frozen=True, slots=True)
class Miswire:
    """``[sim.miswire]``: how the *simulated* robot is wired wrong; the firmware is not told.

    Every key is optional; the defaults are the hardware contract's wiring. A
    real robot's mistakes are found by bring-up and written to ``[wiring]``.
    """

    motor_left_reversed: bool = _flag()  # its leads swapped: the wheel turns backward
    motor_right_reversed: bool = _flag()
    encoder_left_reversed: bool = _flag()  # A and B swapped: it counts down rolling forward
    encoder_right_reversed: bool = _flag()
    imu_mount: str = _mount()  # how the chip really sits (a protocol.imu_mount name)


@dataclass(frozen=True, slots=True)
class Sim:
    """``[sim]``: simulator-only options (sub-tables only today)."""

    miswire: Miswire = field(default_factory=Miswire)


@dataclass(frozen=True, slots=True)
class Wiring:
    """``[wiring]``: the robot's wiring as bring-up found it; the station gives it to the firmware.

    ``imu_mount`` and the reversal flags say how to undo the robot's mistakes
    (a reversed motor is driven the other way, a reversed encoder's count
    negated); ``confirmed`` says they were checked on this robot. Every key is
    optional: a file without the table was never brought up (not confirmed).
    """

    imu_mount: str = _mount()
    motor_left_reversed: bool = _flag()
    motor_right_reversed: bool = _flag()
    encoder_left_reversed: bool = _flag()
    encoder_right_reversed: bool = _flag()
    confirmed: bool = _flag()  # bring-up checked the above on this robot


@dataclass(frozen=True, slots=True)
class Robot:
    """One robot file, validated: what the simulator, design, UI and recordings read.

    Parameters
    ----------
    name : str
        The file's ``name``.
    toml_text : str
        The file's text as read (what a recording stores).
    path : pathlib.Path
        Where it was read from (absolute).
    body, base, motor, driver, battery, encoder, imu, control, sim, wiring
        One value object per table.

    """

    name: str
    toml_text: str
    path: Path
    body: Body
    base: Base
    motor: Motor
    driver: Driver
    battery: Battery
    encoder: Encoder
    imu: Imu
    control: Control
    sim: Sim = field(default_factory=Sim)
    wiring: Wiring = field(default_factory=Wiring)

    @property
    def tilt_cutoff_rad(self) -> float:
        """``control.tilt_cutoff_deg`` in rad."""
        return math.radians(self.control.tilt_cutoff_deg)
