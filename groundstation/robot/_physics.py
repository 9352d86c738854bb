r"""Whether a robot's motors can hold it: the stall force against the force a lean needs.

The criterion (also in the header of ``groundstation/robots/paper.toml``): at
the tilt cut-off ``phi_c``, with the robot at rest, the wheels must be able
to push hard enough that the lean stops growing. The nonlinear wheeled model
(``groundstation/design/README.md``) at rest with ``phi_ddot = 0`` gives

.. math::

    |u_\mathrm{catch}| = \frac{m g l \sin\phi_c}{r + c(\phi_c) / a},\qquad
    c(\phi) = m l \cos\phi - \frac{2 G (G - 1) J_r}{r},\quad
    a = M + m + \frac{J_w + 2 G^2 J_r}{r^2}

(the static torque ``m g l sin(phi_c)`` about the axle, plus what the wheels
must accelerate the base by to get the body's weight back over them, less
the rotors' reaction). The most the motors give at rest is their stall force

.. math::

    u_\mathrm{stall} = \frac{2 G \eta (k_t i_s - \tau_c)}{r},\qquad
    R_a i_s = V - 2 R_\mathrm{int} i_s - V_\mathrm{drop}(i_s)

with no back-EMF (the wheels are still), both motors drawing ``i_s`` from
the battery through its internal resistance, the H-bridge's drop
``drop_v + drop_v_per_a max(0, i - 1 A)``, and the Coulomb friction
``tau_c`` at each shaft. A robot with ``u_catch > u_stall`` falls from the
cut-off before the firmware declares the fault, so the file is refused.

The lever ``r + c/a`` is always positive for ``|phi| < 90 deg``:
``a (r + c/a) = r (M + m) + m l cos(phi) + (J_w + 2 G J_r) / r``, so every
robot's wheels can right its body given enough torque; the rotors' reaction
only shortens the lever (toward ``r / G`` for very heavy rotors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from groundstation.robot._types import Robot

__all__ = [
    "GRAVITY_M_S2",
    "HoldCheck",
    "catch_force_n",
    "hold_check",
    "stall_current_a",
    "stall_force_n",
]

GRAVITY_M_S2 = 9.8
"""Gravity, as the paper's Table 1 (the design uses the same value)."""

_DROP_KNEE_A = 1.0
"""The H-bridge's drop is ``drop_v`` up to this current and grows by ``drop_v_per_a`` above."""


@dataclass(frozen=True, slots=True)
class HoldCheck:
    """The motors-can-hold-it numbers of one robot.

    Parameters
    ----------
    catch_force_n : float
        ``|u|`` needed at the tilt cut-off to stop the lean growing, N.
    stall_force_n : float
        The force-equivalent both motors give at stall, N.
    stall_current_a : float
        Each motor's stall current, A.
    static_torque_n_m : float
        ``m g l sin(cutoff)``, the gravity torque about the axle at the cut-off.

    """

    catch_force_n: float
    stall_force_n: float
    stall_current_a: float
    static_torque_n_m: float

    @property
    def holds(self) -> bool:
        """Whether the motors can catch a lean at the cut-off."""
        return self.catch_force_n <= self.stall_force_n

    @property
    def margin(self) -> float:
        """``stall / catch``: above 1 the motors hold the robot."""
        return self.stall_force_n / self.catch_force_n


def stall_current_a(robot: Robot) -> float:
    """Each motor's stall current: ``R_a i = V - 2 R_int i - V_drop(i)``, solved for ``i`` (A)."""
    v = robot.battery.voltage_v
    r_a = robot.motor.resistance_ohm
    r_batt = 2.0 * robot.battery.internal_resistance_ohm
    drop = robot.driver.drop_v
    below_knee = max(0.0, v - drop) / (r_a + r_batt)
    if below_knee <= _DROP_KNEE_A:
        return below_knee
    slope = robot.driver.drop_v_per_a
    return max(0.0, v - drop + slope * _DROP_KNEE_A) / (r_a + r_batt + slope)


def stall_force_n(robot: Robot) -> float:
    """Both motors' stall torque at the wheels over the wheel radius, N (0 if friction wins)."""
    m = robot.motor
    shaft_n_m = max(
        0.0, m.torque_constant_n_m_per_a * stall_current_a(robot) - m.coulomb_friction_n_m
    )
    return 2.0 * m.gear_ratio * m.gear_efficiency * shaft_n_m / robot.base.wheel_radius_m


def catch_force_n(robot: Robot, tilt_rad: float | None = None) -> float:
    """``|u|`` that stops a lean of ``tilt_rad`` (default: the cut-off) from growing, at rest, N."""
    phi = robot.tilt_cutoff_rad if tilt_rad is None else tilt_rad
    body, base, motor = robot.body, robot.base, robot.motor
    r = base.wheel_radius_m
    g_ratio = motor.gear_ratio
    j_r = motor.rotor_inertia_kg_m2
    a = base.mass_kg + body.mass_kg + (base.wheel_inertia_kg_m2 + 2.0 * g_ratio**2 * j_r) / r**2
    c = body.mass_kg * body.com_height_m * math.cos(phi) - 2.0 * g_ratio * (g_ratio - 1.0) * j_r / r
    torque = body.mass_kg * GRAVITY_M_S2 * body.com_height_m * math.sin(abs(phi))
    return torque / (r + c / a)


def hold_check(robot: Robot) -> HoldCheck:
    """The catch force at the cut-off against the stall force (see the module docstring)."""
    body = robot.body
    return HoldCheck(
        catch_force_n=catch_force_n(robot),
        stall_force_n=stall_force_n(robot),
        stall_current_a=stall_current_a(robot),
        static_torque_n_m=body.mass_kg
        * GRAVITY_M_S2
        * body.com_height_m
        * math.sin(robot.tilt_cutoff_rad),
    )
