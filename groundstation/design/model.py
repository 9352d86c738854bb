"""The paper's linearised cart-pendulum: plant parameters and state-space models.

This module owns the numbers of the paper's Table 1 and the two linear models
built from them:

* the reduced model of eqs. (17)/(19), states ``[phi, phi_dot]``, which the
  paper designs its gains for (Tables 2 and 3), and
* the full model of eq. (15), states ``[x, x_dot, phi, phi_dot]``, with the
  viscous friction ``b`` of eq. (1), for position hold (issue 9).

Signs follow the hardware contract: ``x`` positive forward, ``u`` the
horizontal force on the cart in N (positive drives the robot forward), ``phi``
the body pitch in rad, positive with the top leaning **backward** (toward
``-x``). With these signs the paper's printed equations hold unchanged: a
forward force rotates the body backward (``B[phi_dot] > 0``) and
``u = -K x`` with positive ``K_phi``, ``K_phidot`` stabilises it.

Errata of the paper that this module corrects (see ``NOTES.md``):

* eqs. (15)/(17) print the ``phi_ddot`` input entry as ``m l^2 / den``; the
  paper's own number 6.9002 (eq. (19)) is ``m l / den``, the textbook value.
* eq. (15) prints the ``phi`` column of the ``x_ddot`` row as ``0 / den`` and
  puts ``m^2 g l^2 / den`` under ``phi_dot``, and its third row is all zeros:
  the coupling belongs under ``phi`` and the third row is ``phi_dot``'s
  kinematics ``[0, 0, 0, 1]``. Written as printed, the model would not even
  contain ``d(phi)/dt = phi_dot``.
* eqs. (6)-(13) write ``(l + m l^2)`` where ``(I + m l^2)`` is meant (the
  state-space form (15) has the correct ``I``); the constant term of the
  denominator of (13) is ``b m g l``, not ``b m g``; and (14), printed equal
  to (13), is ``x/u = ((I + m l^2) s^2 - m g l) / (s (q s^3 + ...))``.
  The tests check :func:`full_model` against the corrected (13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
from numpy.typing import NDArray

from groundstation.errors import DesignError

__all__ = [
    "DEFAULT_FRICTION_N_S_PER_M",
    "PAPER_PLANT",
    "LinearModel",
    "PlantParams",
    "full_model",
    "model_for_states",
    "reduced_model",
]

FloatArray = NDArray[np.float64]

DEFAULT_FRICTION_N_S_PER_M = 0.1
"""Default viscous friction ``b`` (N s/m) of eq. (1); the paper does not give it.

0.1 N s/m is the value of the textbook cart-pendulum this model comes from
(University of Michigan CTMS "Inverted Pendulum", whose eqs. (1)-(15) the
paper follows) and is the right order for rolling resistance plus gearbox
drag of a 0.57 kg robot on 25GA370 gear motors: at 0.5 m/s it costs 0.05 N,
0.5 % of the 10 N the drive delivers at full duty. It only shapes the
4-state design (the 2-state model has no ``x_dot``). Identify the real value
from a recording with :func:`groundstation.design.friction.identify_friction`
(see ``groundstation/design/README.md``).
"""


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Physical parameters of the cart-pendulum, the paper's Table 1 by default.

    Parameters
    ----------
    M : float
        Cart (wheels, motors, axle) mass, kg. Table 1: 0.285.
    m : float
        Pendulum (body) mass, kg. Table 1: 0.285.
    l : float
        Distance from the axle to the body's centre of mass, m. Table 1: 0.0565.
    g : float
        Gravity, m/s^2. Table 1: 9.8.
    L : float
        Body length, m (``l = L / 2``). Table 1: 0.113.
    I : float
        Body moment of inertia, kg m^2. Table 1 defines ``I = m L^2`` =
        0.003639165; pass it explicitly when you change ``m`` or ``L``.
    b : float
        Viscous friction of the cart, N s/m (eq. (1)); not in the paper, see
        :data:`DEFAULT_FRICTION_N_S_PER_M`.

    Raises
    ------
    DesignError
        If a value is not finite, a mass, length, ``g`` or ``I`` is not
        positive, or ``b`` is negative.

    """

    M: float = 0.285
    m: float = 0.285
    l: float = 0.0565  # noqa: E741 (the paper's symbol, kept so eq. (15) reads as printed)
    g: float = 9.8
    L: float = 0.113
    I: float = 0.285 * 0.113**2  # noqa: E741 (the paper's symbol)
    b: float = DEFAULT_FRICTION_N_S_PER_M

    def __post_init__(self) -> None:
        for name in ("M", "m", "l", "g", "L", "I", "b"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise DesignError(f"plant parameter {name} = {value} is not finite")
            if name == "b":
                if value < 0.0:
                    raise DesignError(f"plant friction b = {value} N s/m must be >= 0")
            elif value <= 0.0:
                raise DesignError(f"plant parameter {name} = {value} must be > 0")

    @property
    def denominator(self) -> float:
        """``I (M + m) + M m l^2`` (kg^2 m^2), the common denominator of eq. (15)."""
        return self.I * (self.M + self.m) + self.M * self.m * self.l**2


PAPER_PLANT = PlantParams()
"""Table 1 of the paper with the default friction ``b``."""


@dataclass(frozen=True, slots=True, eq=False)
class LinearModel:
    """A continuous linear plant ``x_dot = A x + B u``, ``y = C x`` with named states.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix (read-only).
    B : ndarray, shape (n, 1)
        Input matrix for ``u`` in N (read-only).
    C : ndarray, shape (p, n)
        Output matrix (read-only).
    states : tuple of str
        State names with units, e.g. ``("phi_rad", "phi_dot_rad_s")``.
    gain_fields : tuple of str
        The PARAMS field that carries each state's gain (``k_phi``, ...).
    weight_fields : tuple of str
        The PARAMS field that carries each state's LQR weight (``q_phi``, ...).
    plant : PlantParams
        The parameters the matrices were computed from.
    kind : {"reduced", "full"}
        Which of the paper's models this is.

    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    states: tuple[str, ...]
    gain_fields: tuple[str, ...]
    weight_fields: tuple[str, ...]
    plant: PlantParams
    kind: Literal["reduced", "full"]

    def _key(self) -> tuple[object, ...]:
        return (
            self.kind,
            self.states,
            self.gain_fields,
            self.weight_fields,
            self.plant,
            self.A.shape,
            self.A.tobytes(),
            self.B.tobytes(),
            self.C.shape,
            self.C.tobytes(),
        )

    # Value semantics over the matrices' contents: the dataclass default would compare
    # numpy arrays element-wise (ambiguous truth value) and cannot hash them.
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LinearModel):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return len(self.states)

    def to_ss(self) -> control.StateSpace:
        """The model as a continuous python-control state-space system (``D = 0``)."""
        return control.ss(self.A, self.B, self.C, np.zeros((self.C.shape[0], 1)))


def _frozen(rows: list[list[float]]) -> FloatArray:
    array = np.array(rows, dtype=np.float64)
    array.setflags(write=False)
    return array


def reduced_model(plant: PlantParams = PAPER_PLANT) -> LinearModel:
    r"""The paper's reduced model, eq. (17) with the erratum corrected.

    .. math::

        \frac{d}{dt}\begin{bmatrix}\phi \\ \dot\phi\end{bmatrix} =
        \begin{bmatrix}0 & 1 \\ \frac{m g l (M + m)}{d} & 0\end{bmatrix}
        \begin{bmatrix}\phi \\ \dot\phi\end{bmatrix} +
        \begin{bmatrix}0 \\ \frac{m l}{d}\end{bmatrix} u,
        \qquad d = I (M + m) + M m l^2,\quad y = \phi

    It is the ``phi`` subsystem of the full model exactly when ``b = 0``
    (friction is the only coupling from ``x_dot`` into ``phi_ddot``), so the
    friction ``b`` does not enter it.

    Parameters
    ----------
    plant : PlantParams, optional
        Parameters; the paper's Table 1 by default.

    Returns
    -------
    LinearModel
        States ``[phi (rad), phi_dot (rad/s)]``; for Table 1
        ``A[1, 0] = 38.5447`` 1/s^2 and ``B[1, 0] = 6.9002`` rad/(s^2 N).

    Examples
    --------
    >>> model = reduced_model()
    >>> round(float(model.A[1, 0]), 4), round(float(model.B[1, 0]), 4)
    (38.5447, 6.9002)

    """
    p = plant
    den = p.denominator
    a21 = p.m * p.g * p.l * (p.M + p.m) / den
    b2 = p.m * p.l / den
    return LinearModel(
        A=_frozen([[0.0, 1.0], [a21, 0.0]]),
        B=_frozen([[0.0], [b2]]),
        C=_frozen([[1.0, 0.0]]),
        states=("phi_rad", "phi_dot_rad_s"),
        gain_fields=("k_phi", "k_phidot"),
        weight_fields=("q_phi", "q_phidot"),
        plant=p,
        kind="reduced",
    )


def full_model(plant: PlantParams = PAPER_PLANT) -> LinearModel:
    r"""The full cart-pendulum of eq. (15) with friction ``b``, errata corrected.

    .. math::

        \frac{d}{dt}\begin{bmatrix}x \\ \dot x \\ \phi \\ \dot\phi\end{bmatrix} =
        \begin{bmatrix}
        0 & 1 & 0 & 0 \\
        0 & -\frac{(I + m l^2) b}{d} & \frac{m^2 g l^2}{d} & 0 \\
        0 & 0 & 0 & 1 \\
        0 & -\frac{m l b}{d} & \frac{m g l (M + m)}{d} & 0
        \end{bmatrix}
        \begin{bmatrix}x \\ \dot x \\ \phi \\ \dot\phi\end{bmatrix} +
        \begin{bmatrix}0 \\ \frac{I + m l^2}{d} \\ 0 \\ \frac{m l}{d}\end{bmatrix} u,
        \qquad y = \begin{bmatrix}x \\ \phi\end{bmatrix}

    Parameters
    ----------
    plant : PlantParams, optional
        Parameters including the friction ``b``; Table 1 and the default
        ``b`` by default.

    Returns
    -------
    LinearModel
        States ``[x (m), x_dot (m/s), phi (rad), phi_dot (rad/s)]``.

    Examples
    --------
    >>> model = full_model()
    >>> [round(float(v), 4) for v in model.A[3]]
    [0.0, -0.69, 38.5447, 0.0]

    """
    p = plant
    den = p.denominator
    inertia_sum = p.I + p.m * p.l**2
    return LinearModel(
        A=_frozen(
            [
                [0.0, 1.0, 0.0, 0.0],
                [0.0, -inertia_sum * p.b / den, p.m**2 * p.g * p.l**2 / den, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, -p.m * p.l * p.b / den, p.m * p.g * p.l * (p.M + p.m) / den, 0.0],
            ]
        ),
        B=_frozen([[0.0], [inertia_sum / den], [0.0], [p.m * p.l / den]]),
        C=_frozen([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]),
        states=("x_m", "x_dot_m_s", "phi_rad", "phi_dot_rad_s"),
        gain_fields=("k_x", "k_xdot", "k_phi", "k_phidot"),
        weight_fields=("q_x", "q_xdot", "q_phi", "q_phidot"),
        plant=p,
        kind="full",
    )


def model_for_states(n_states: int, plant: PlantParams = PAPER_PLANT) -> LinearModel:
    """The reduced model for 2 states, the full model for 4.

    Parameters
    ----------
    n_states : {2, 4}
        Number of states.
    plant : PlantParams, optional
        Parameters; Table 1 by default.

    Returns
    -------
    LinearModel

    Raises
    ------
    DesignError
        For any other number of states.

    """
    if n_states == 2:
        return reduced_model(plant)
    if n_states == 4:
        return full_model(plant)
    raise DesignError(f"the model has 2 or 4 states, not {n_states}")
