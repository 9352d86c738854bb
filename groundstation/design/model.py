"""The robot's linear models: the paper's cart-pendulum and the wheeled robot.

This module owns the numbers of the paper's Table 1 and the linear models
built from them:

* the reduced model of eqs. (17)/(19), states ``[phi, phi_dot]``, which the
  paper designs its gains for (Tables 2 and 3),
* the full model of eq. (15), states ``[x, x_dot, phi, phi_dot]``, with the
  viscous friction ``b`` of eq. (1), for position hold, and
* the wheeled inverted pendulum (:func:`wheeled_model`, 2 or 4 states): the
  motors sit in the body, so their torque turns the wheels and its reaction
  turns the body, and the rotors spin at ``G`` times the wheels' speed
  relative to the body. Its parameters (:class:`WheeledParams`) come from a
  robot file; the derivation (Lagrange) is in ``README.md`` here.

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
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import control
import numpy as np
from numpy.typing import NDArray

from groundstation.errors import DesignError

if TYPE_CHECKING:
    from groundstation.robot import Robot

__all__ = [
    "DEFAULT_FRICTION_N_S_PER_M",
    "PAPER_PLANT",
    "Dynamics",
    "LinearModel",
    "PlantParams",
    "WheeledParams",
    "full_model",
    "model_for_states",
    "reduced_model",
    "wheeled_model",
]

Dynamics = Literal["cart", "wheeled"]
"""Which plant a linear model describes: the paper's cart-pendulum or the wheeled robot."""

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


@dataclass(frozen=True, slots=True)
class WheeledParams:
    r"""Parameters of the wheeled inverted pendulum: the body and base plus the drive train.

    Parameters
    ----------
    body_base : PlantParams
        Masses ``M`` (base), ``m`` (body), ``l``, ``L``, ``I``, ``g`` and the
        rolling friction ``b``: the same numbers the cart model reads.
    r : float
        Wheel radius, m.
    G : float
        Gear ratio (motor turns per wheel turn), >= 1.
    J_r : float
        Inertia of one motor's rotor about its axis, kg m^2 (there are two).
    J_w : float
        Inertia of both wheels about the axle, kg m^2.

    Raises
    ------
    DesignError
        If a value is not finite, ``r`` is not positive, ``G < 1``, or an
        inertia is negative.

    """

    body_base: PlantParams = field(default_factory=PlantParams)
    r: float = 0.0325
    G: float = 1.0
    J_r: float = 0.0
    J_w: float = 0.0

    def __post_init__(self) -> None:
        for name in ("r", "G", "J_r", "J_w"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise DesignError(f"plant parameter {name} = {value} is not finite")
        if self.r <= 0.0:
            raise DesignError(f"plant wheel radius r = {self.r} m must be > 0")
        if self.G < 1.0:
            raise DesignError(f"plant gear ratio G = {self.G} must be >= 1")
        for name in ("J_r", "J_w"):
            if getattr(self, name) < 0.0:
                raise DesignError(f"plant inertia {name} = {getattr(self, name)} must be >= 0")

    @classmethod
    def from_robot(cls, robot: Robot) -> WheeledParams:
        """The parameters of a robot file (``g`` = 9.8 m/s^2 as Table 1)."""
        from groundstation.robot import GRAVITY_M_S2

        body, base, motor = robot.body, robot.base, robot.motor
        return cls(
            body_base=PlantParams(
                M=base.mass_kg,
                m=body.mass_kg,
                l=body.com_height_m,
                g=GRAVITY_M_S2,
                L=body.height_m,
                I=body.inertia_kg_m2,
                b=base.friction_n_s_per_m,
            ),
            r=base.wheel_radius_m,
            G=motor.gear_ratio,
            J_r=motor.rotor_inertia_kg_m2,
            J_w=base.wheel_inertia_kg_m2,
        )

    @property
    def a(self) -> float:
        """``M + m + (J_w + 2 G^2 J_r) / r^2`` (kg): the mass ``x_ddot`` sees."""
        p = self.body_base
        return p.M + p.m + (self.J_w + 2.0 * self.G**2 * self.J_r) / self.r**2

    @property
    def c(self) -> float:
        """``m l - 2 G (G - 1) J_r / r`` (kg m): the coupling of ``x_ddot`` and ``phi_ddot``."""
        p = self.body_base
        return p.m * p.l - 2.0 * self.G * (self.G - 1.0) * self.J_r / self.r

    @property
    def d(self) -> float:
        """``I + m l^2 + 2 (G - 1)^2 J_r`` (kg m^2): the inertia ``phi_ddot`` sees."""
        p = self.body_base
        return p.I + p.m * p.l**2 + 2.0 * (self.G - 1.0) ** 2 * self.J_r

    @property
    def determinant(self) -> float:
        """``a d - c^2`` (kg^2 m^2), the mass matrix's determinant (> 0 for any real robot)."""
        return self.a * self.d - self.c**2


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
    plant : PlantParams or WheeledParams
        The parameters the matrices were computed from.
    kind : {"reduced", "full"}
        Which states: ``reduced`` ``[phi, phi_dot]``, ``full`` ``[x, x_dot, phi, phi_dot]``.
    dynamics : {"cart", "wheeled"}, optional
        The paper's cart-pendulum (default) or the wheeled robot.

    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    states: tuple[str, ...]
    gain_fields: tuple[str, ...]
    weight_fields: tuple[str, ...]
    plant: PlantParams | WheeledParams
    kind: Literal["reduced", "full"]
    dynamics: Dynamics = "cart"

    def _key(self) -> tuple[object, ...]:
        return (
            self.kind,
            self.dynamics,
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


def wheeled_model(robot_or_params: Robot | WheeledParams, n_states: int) -> LinearModel:
    r"""The wheeled inverted pendulum, linearised about upright at rest.

    Motors in the body, wheels rolling without slip, ``u`` the motors' total
    torque at the wheels over ``r`` (force-equivalent, N):

    .. math::

        a \ddot x - c \ddot\phi = u - b \dot x, \qquad
        d \ddot\phi - c \ddot x - m g l \phi = u r

    with :attr:`WheeledParams.a`, ``c``, ``d``. Solved for the accelerations,
    with ``D = a d - c^2``:

    .. math::

        \ddot x = \frac{-d b \dot x + c m g l \phi + (d + c r) u}{D}, \qquad
        \ddot\phi = \frac{-c b \dot x + a m g l \phi + (c + a r) u}{D}

    so ``a21 = m g l / (d - c^2 / a)`` and ``b2 = (r + c / a) / (d - c^2 / a)``.
    The 2-state model is the ``phi`` subsystem without the friction's
    coupling, exactly as :func:`reduced_model` is for the cart. With
    ``J_r = J_w = 0`` and ``r -> 0`` the equations are the cart's eq. (15).

    Parameters
    ----------
    robot_or_params : Robot or WheeledParams
        A robot file (:func:`groundstation.robot.load_robot`) or parameters.
    n_states : {2, 4}
        ``[phi, phi_dot]`` or ``[x, x_dot, phi, phi_dot]``.

    Returns
    -------
    LinearModel
        ``dynamics = "wheeled"``, ``plant`` the :class:`WheeledParams`.

    Raises
    ------
    DesignError
        For a number of states other than 2 or 4.

    Examples
    --------
    The paper's Table 1 on massless wheels and rotors, then ``paper.toml``:

    >>> model = wheeled_model(WheeledParams(), 2)
    >>> round(float(model.A[1, 0]), 4), round(float(model.B[1, 0]), 4)
    (38.5447, 14.8386)
    >>> from groundstation.robot import load_robot
    >>> model = wheeled_model(load_robot(), 2)
    >>> round(float(model.A[1, 0]), 2), round(float(model.B[1, 0]), 2)
    (29.02, 3.98)

    """
    params = (
        robot_or_params
        if isinstance(robot_or_params, WheeledParams)
        else WheeledParams.from_robot(robot_or_params)
    )
    p = params.body_base
    a, c, d, r = params.a, params.c, params.d, params.r
    det = params.determinant
    gravity = p.m * p.g * p.l
    if n_states == 2:
        return LinearModel(
            A=_frozen([[0.0, 1.0], [a * gravity / det, 0.0]]),
            B=_frozen([[0.0], [(c + a * r) / det]]),
            C=_frozen([[1.0, 0.0]]),
            states=("phi_rad", "phi_dot_rad_s"),
            gain_fields=("k_phi", "k_phidot"),
            weight_fields=("q_phi", "q_phidot"),
            plant=params,
            kind="reduced",
            dynamics="wheeled",
        )
    if n_states == 4:
        return LinearModel(
            A=_frozen(
                [
                    [0.0, 1.0, 0.0, 0.0],
                    [0.0, -d * p.b / det, c * gravity / det, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                    [0.0, -c * p.b / det, a * gravity / det, 0.0],
                ]
            ),
            B=_frozen([[0.0], [(d + c * r) / det], [0.0], [(c + a * r) / det]]),
            C=_frozen([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]),
            states=("x_m", "x_dot_m_s", "phi_rad", "phi_dot_rad_s"),
            gain_fields=("k_x", "k_xdot", "k_phi", "k_phidot"),
            weight_fields=("q_x", "q_xdot", "q_phi", "q_phidot"),
            plant=params,
            kind="full",
            dynamics="wheeled",
        )
    raise DesignError(f"the model has 2 or 4 states, not {n_states}")
