"""Two independent ways to the wheeled robot's accelerations, for the tests.

``lagrangian_accelerations`` knows only the robot's geometry: where the body's
centre of mass is, how fast the wheels, the body and the rotors turn, and
where the motors' torque does work. It differentiates the kinetic and
potential energy numerically and solves the Euler-Lagrange equations, so it
shares no formula with ``groundstation.design.model``. ``closed_form_accelerations``
is the nonlinear model of ``groundstation/design/README.md`` as written there.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from groundstation.design.model import WheeledParams

FloatArray = NDArray[np.float64]

_H = 1e-6
"""Finite-difference step for the derivatives in q (rad, m)."""


def _rates(p: WheeledParams, v: FloatArray) -> tuple[float, float, float]:
    """Wheel, body and rotor angular rates, all positive in the sense of forward rolling."""
    x_dot, phi_dot = v
    wheel = x_dot / p.r  # rolling without slip
    body = -phi_dot  # phi is positive leaning backward, against forward rolling
    rotor = body + p.G * (wheel - body)  # the stator turns with the body
    return wheel, body, rotor


def kinetic_energy(p: WheeledParams, q: FloatArray, v: FloatArray) -> float:
    s = p.body_base
    _, phi = q
    x_dot, phi_dot = v
    wheel, body, rotor = _rates(p, v)
    # The body's centre of mass is at (x - l sin(phi), l cos(phi)).
    com_vx = x_dot - s.l * math.cos(phi) * phi_dot
    com_vz = -s.l * math.sin(phi) * phi_dot
    return 0.5 * float(
        s.M * x_dot**2
        + p.J_w * wheel**2
        + 2.0 * p.J_r * rotor**2
        + s.m * (com_vx**2 + com_vz**2)
        + s.I * body**2
    )


def potential_energy(p: WheeledParams, q: FloatArray) -> float:
    s = p.body_base
    return s.m * s.g * s.l * math.cos(q[1])


def generalised_force(p: WheeledParams, v: FloatArray, u: float) -> FloatArray:
    """The motors' power u r (wheel rate - body rate), as a force on each coordinate; friction."""
    force = np.zeros(2)
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1.0
        wheel, body, _ = _rates(p, e)
        force[j] = u * p.r * (wheel - body)
    force[0] -= p.body_base.b * v[0]
    return force


def mass_matrix(p: WheeledParams, q: FloatArray) -> FloatArray:
    """The Hessian of T in v, exact from unit steps because T is quadratic in v."""
    eye = np.eye(2)
    zero = np.zeros(2)
    mass = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            mass[i, j] = (
                kinetic_energy(p, q, eye[i] + eye[j])
                - kinetic_energy(p, q, eye[i])
                - kinetic_energy(p, q, eye[j])
                + kinetic_energy(p, q, zero)
            )
    return mass


def _d_dq(f: Callable[[FloatArray], FloatArray | float], q: FloatArray) -> FloatArray:
    """Central differences in each coordinate: column k is df/dq_k."""
    columns = []
    for k in range(2):
        e = np.zeros(2)
        e[k] = _H
        columns.append((np.asarray(f(q + e)) - np.asarray(f(q - e))) / (2 * _H))
    return np.array(columns).T


def lagrangian_accelerations(
    p: WheeledParams, q: FloatArray, v: FloatArray, u: float
) -> FloatArray:
    """``[x_ddot, phi_ddot]`` from d/dt dT/dv - dT/dq + dV/dq = Q, all derivatives numerical."""
    mass = mass_matrix(p, q)
    # dT/dv = mass(q) v, so d/dt (dT/dv) = mass v_dot + (d(mass(q) v)/dq) v.
    momentum_rate = _d_dq(lambda z: mass_matrix(p, z) @ v, q) @ v
    dt_dq = _d_dq(lambda z: kinetic_energy(p, z, v), q)
    dv_dq = _d_dq(lambda z: potential_energy(p, z), q)
    rhs = generalised_force(p, v, u) - momentum_rate + dt_dq - dv_dq
    return np.asarray(np.linalg.solve(mass, rhs), dtype=np.float64)


def closed_form_accelerations(
    p: WheeledParams, q: FloatArray, v: FloatArray, u: float
) -> FloatArray:
    """The README's nonlinear model: ``a x'' - c(phi) phi'' = u - b x' - m l sin(phi) phi'^2``,
    ``d phi'' - c(phi) x'' = u r + m g l sin(phi)``."""
    _, x_ddot, _, phi_ddot = derivative(p, (float(q[0]), float(v[0]), float(q[1]), float(v[1])), u)
    return np.array([x_ddot, phi_ddot])


State = tuple[float, float, float, float]  # x (m), x_dot (m/s), phi (rad), phi_dot (rad/s)


def derivative(p: WheeledParams, state: State, u: float) -> State:
    """The nonlinear model's state derivative, in scalars (fast enough for long runs)."""
    s = p.body_base
    _, x_dot, phi, phi_dot = state
    c_phi = s.m * s.l * math.cos(phi) - 2.0 * p.G * (p.G - 1.0) * p.J_r / p.r
    a, d = p.a, p.d
    rhs1 = u - s.b * x_dot - s.m * s.l * math.sin(phi) * phi_dot**2
    rhs2 = u * p.r + s.m * s.g * s.l * math.sin(phi)
    det = a * d - c_phi * c_phi
    # [[a, -c], [-c, d]] [x'', phi''] = [rhs1, rhs2]
    x_ddot = (d * rhs1 + c_phi * rhs2) / det
    phi_ddot = (c_phi * rhs1 + a * rhs2) / det
    return (x_dot, x_ddot, phi_dot, phi_ddot)


def rk4_step(p: WheeledParams, state: State, u: float, h: float) -> State:
    """One RK4 step of length h with u held (a zero-order hold, as the firmware's PWM)."""

    def shifted(k: State, f: float) -> State:
        return (
            state[0] + f * k[0],
            state[1] + f * k[1],
            state[2] + f * k[2],
            state[3] + f * k[3],
        )

    k1 = derivative(p, state, u)
    k2 = derivative(p, shifted(k1, 0.5 * h), u)
    k3 = derivative(p, shifted(k2, 0.5 * h), u)
    k4 = derivative(p, shifted(k3, h), u)
    return (
        state[0] + h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        state[1] + h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        state[2] + h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
        state[3] + h / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
    )


def numerical_linearisation(p: WheeledParams) -> tuple[FloatArray, FloatArray]:
    """``A``, ``B`` of ``[x, x_dot, phi, phi_dot]`` from the Lagrangian, by central differences."""

    def f(state: FloatArray, u: float) -> FloatArray:
        q = np.array([state[0], state[2]])
        v = np.array([state[1], state[3]])
        acc = lagrangian_accelerations(p, q, v, u)
        return np.array([state[1], acc[0], state[3], acc[1]])

    h = 1e-4  # outer step: well above the inner differences' round-off
    a = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        a[:, j] = (f(e, 0.0) - f(-e, 0.0)) / (2 * h)
    b = ((f(np.zeros(4), h) - f(np.zeros(4), -h)) / (2 * h)).reshape(4, 1)
    return a, b
