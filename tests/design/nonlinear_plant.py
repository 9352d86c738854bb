"""The paper's nonlinear cart-pendulum for design tests (an independent check of the linear model).

Equations (3) and (6) with I (the paper's ``l + m l^2`` read as ``I + m l^2``) and friction b,
in the hardware contract's signs (phi positive leaning backward):

    (M + m) x'' + b x' - m l phi'' cos phi + m l phi'^2 sin phi = u
    (I + m l^2) phi'' - m g l sin phi = m l x'' cos phi
"""

from __future__ import annotations

import math

from groundstation.design.model import PlantParams

State = tuple[float, float, float, float]  # x (m), x_dot (m/s), phi (rad), phi_dot (rad/s)


def derivative(plant: PlantParams, state: State, u: float) -> State:
    _, x_dot, phi, phi_dot = state
    c, s = math.cos(phi), math.sin(phi)
    # [[M + m, -m l c], [-m l c, I + m l^2]] [x'', phi''] = [rhs1, rhs2]
    a11, a12 = plant.M + plant.m, -plant.m * plant.l * c
    a22 = plant.I + plant.m * plant.l**2
    rhs1 = u - plant.b * x_dot - plant.m * plant.l * phi_dot**2 * s
    rhs2 = plant.m * plant.g * plant.l * s
    det = a11 * a22 - a12 * a12
    x_ddot = (rhs1 * a22 - a12 * rhs2) / det
    phi_ddot = (a11 * rhs2 - a12 * rhs1) / det
    return (x_dot, x_ddot, phi_dot, phi_ddot)


def rk4_step(plant: PlantParams, state: State, u: float, h: float) -> State:
    """One RK4 step of length h with u held (a zero-order hold, as the firmware's PWM)."""

    def shifted(d: State, f: float) -> State:
        return (
            state[0] + f * d[0],
            state[1] + f * d[1],
            state[2] + f * d[2],
            state[3] + f * d[3],
        )

    k1 = derivative(plant, state, u)
    k2 = derivative(plant, shifted(k1, 0.5 * h), u)
    k3 = derivative(plant, shifted(k2, 0.5 * h), u)
    k4 = derivative(plant, shifted(k3, h), u)
    return (
        state[0] + h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        state[1] + h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        state[2] + h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
        state[3] + h / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
    )
