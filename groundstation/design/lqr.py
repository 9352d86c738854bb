"""LQR gain design and the checks that decide whether gains may be sent.

This module owns the station's one path from weights to gains
(:func:`design_lqr`) and the gate for gains typed in by an expert
(:func:`validate_gains`). Both return frozen results that list every check
that ran, and raise :class:`~groundstation.errors.DesignError` with the reason
on the first check that fails, so a design that exists is a design the
firmware accepts and that stabilises the nominal model.

The Riccati equations are solved by python-control (``control.lqr``,
``control.dlqr``); nothing here hand-writes them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
from numpy.typing import NDArray

from groundstation.design.bounds import check_in_bounds, param_bounds
from groundstation.design.model import LinearModel, model_for_states, reduced_model
from groundstation.errors import DesignError

__all__ = [
    "DEFAULT_INITIAL_TILT_DEG",
    "POSITION_HOLD_STIFF_WEIGHTS",
    "POSITION_HOLD_WEIGHTS",
    "SETTLING_FRACTION",
    "STABILITY_MARGIN_RAD_S",
    "Check",
    "GainCheck",
    "LqrDesign",
    "design_lqr",
    "validate_gains",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

DEFAULT_INITIAL_TILT_DEG = 5.0
"""Initial tilt for the reported optimal cost ``x0' P x0`` (the issue's 5 deg release)."""

SETTLING_FRACTION = 0.02
"""Settling band of the estimated settling time (the 2 % criterion)."""

STABILITY_MARGIN_RAD_S = 1e-6
"""A closed loop is stable when every (s-plane equivalent) pole has Re < -this.

A pole at exactly 0, as the uncontrolled position of the paper's 2-state law
leaves in the 4-state model, is not stable: the robot drifts.
"""

POSITION_HOLD_WEIGHTS = (0.1, 0.0, 1650.0, 25.0)
"""Default ``(q_x, q_xdot, q_phi, q_phidot)`` of the 4-state design (with ``r = 3``).

The paper's phi weights plus a gentle position weight, chosen for issue 9's
acceptance on the linear model with the default friction: a push of 1 rad/s
recovers (``|phi| < 1 deg`` for good) in 0.12 s, as fast as the paper's
2-state design (0.18 s), because returning to the start never needs more
than 0.7 deg of tilt. The price is a slow return: the push carries the robot
0.60 m away and it is back within 5 cm after 14 s (a 5 deg release: 0.26 m,
12 s); nothing drifts (``|x| < 1e-4`` m after 60 s). K = [-0.1826, -1.0849,
31.3530, 4.4504], poles -20.14, -8.26, -0.19 +- 0.19j.

On the simulated DC-motor robot (real firmware, wheeled design) it does not
hold: the drive makes up for the motors' Coulomb friction (2.8 N at u) only in
part at low wheel speed, and a k_x of -0.18 N/m answers the 0.3 N it falls
short only 1.6 m away. Noise-free, it rolls back at ~0.05 m/s: 1.64 m peak to
peak from 25 s to 65 s. On the ideal force source it recovers in 0.93 s (0.12 s
with ``kf_r = 100``) and wanders up to 6 cm. See
``groundstation/design/README.md``, "On the simulated robot".
"""

POSITION_HOLD_STIFF_WEIGHTS = (10000.0, 1000.0, 1650.0, 25.0)
"""The stiff alternative: it holds 5 cm on the DC-motor robot, at the price of lean.

Stiff enough for the motors' Coulomb friction. The firmware's drive
compensates a stuck wheel's friction only in part below |u| = 2.8 N (both
wheels' friction), so a wheel at rest starts to turn only from |u| = 1.4 N:
the position error that the loop needs to command that is 1.4 N / |k_x|. With
(1000, 100) that was 7.7 cm, and the robot stuck and slipped +-8 cm. Here it
is 2.4 cm. On the wheeled model K = [-57.7350, -45.3608, 75.3860, 13.2298]
(poles -14.66, -8.04, -2.59 +- 1.29j). On the paper's cart it would be K =
[-57.7350, -40.5304, 116.0260, 19.4115]: the presets are for the wheeled model.

On the simulated DC robot (the real firmware, seed 3, 5 deg release, 1 rad/s
push): the push leans it 8.7 deg and moves it at most 4.0 cm. Over the 60 s
after it, it stays within 2.9 cm of its start. It never comes to rest: it
sticks and slips between -2.2 and +2.9 cm with |phi| up to 1.6 deg (see
``groundstation/design/README.md``).
"""


@dataclass(frozen=True, slots=True)
class Check:
    """One validation step that ran, with what it found.

    Parameters
    ----------
    name : str
        Short name, e.g. ``"Q positive semidefinite"``.
    passed : bool
        Whether it passed (a failed check raises, so results hold passed ones).
    detail : str
        One line with the numbers behind the verdict.

    """

    name: str
    passed: bool
    detail: str


@dataclass(frozen=True, slots=True)
class LqrDesign:
    """A validated LQR design.

    Parameters
    ----------
    K : tuple of float
        State-feedback gains of ``u = -K x``, in the order of ``states``
        (2-state: ``(k_phi, k_phidot)``; 4-state: ``(k_x, k_xdot, k_phi, k_phidot)``).
    gain_fields : tuple of str
        The PARAMS field of each gain.
    states : tuple of str
        State names with units.
    q : tuple of float
        Diagonal of the state weight ``Q``.
    r : float
        Input weight ``R``.
    rate_hz : float or None
        Loop rate of a discrete design, None for the continuous design (as the paper).
    poles : tuple of complex
        Closed-loop poles of ``A - B K``: s-plane (rad/s) for a continuous
        design, z-plane for a discrete one.
    poles_s : tuple of complex
        The same poles in the s-plane (``log(z) / dt`` for a discrete design), rad/s.
    damping : tuple of float
        Damping ratio of each pole (``control.damp``).
    natural_freq_rad_s : tuple of float
        Natural frequency of each pole, rad/s (``control.damp``).
    settling_time_s : float
        Estimated 2 % settling time from the slowest pole,
        ``ln(1 / 0.02) / min(-Re(s))``.
    initial_tilt_deg : float
        Tilt ``phi0`` of the initial state ``x0`` (all other states zero).
    cost_x0 : float
        ``x0' P x0``: the optimal cost ``J`` from ``x0``, with ``phi`` in rad.
        Continuous: ``integral (x'Qx + u'Ru) dt``; discrete: the firmware's sum
        ``sum (x'Qx + u'Ru) dt`` over loop iterations (``Q dt``, ``R dt`` in ``dlqr``).
    P : tuple of tuple of float
        Riccati solution (``S`` of ``control.lqr``/``dlqr``).
    stable : bool
        Every pole strictly inside the stable region (always True for a
        returned design; kept so that reports state it).
    checks : tuple of Check
        Every check that ran, in order.
    model : LinearModel
        The model designed for.

    """

    K: tuple[float, ...]
    gain_fields: tuple[str, ...]
    states: tuple[str, ...]
    q: tuple[float, ...]
    r: float
    rate_hz: float | None
    poles: tuple[complex, ...]
    poles_s: tuple[complex, ...]
    damping: tuple[float, ...]
    natural_freq_rad_s: tuple[float, ...]
    settling_time_s: float
    initial_tilt_deg: float
    cost_x0: float
    P: tuple[tuple[float, ...], ...]
    stable: bool
    checks: tuple[Check, ...]
    model: LinearModel

    @property
    def discrete(self) -> bool:
        """Whether this is a discrete design at ``rate_hz``."""
        return self.rate_hz is not None

    @property
    def gains(self) -> dict[str, float]:
        """The gains by PARAMS field name; fields the model lacks are 0 (the paper's mode)."""
        out = {"k_x": 0.0, "k_xdot": 0.0, "k_phi": 0.0, "k_phidot": 0.0}
        out.update(zip(self.gain_fields, self.K, strict=True))
        return out


@dataclass(frozen=True, slots=True)
class GainCheck:
    """Gains that passed :func:`validate_gains`.

    Parameters
    ----------
    K : tuple of float
        ``(k_x, k_xdot, k_phi, k_phidot)`` as checked.
    mode : {"balance", "position_hold"}
        ``"balance"`` (the paper's 2-state law, ``k_x = k_xdot = 0``, checked
        on the reduced model) or ``"position_hold"`` (checked on the full model).
    poles : tuple of complex
        Closed-loop poles (z-plane when ``rate_hz`` was given, else s-plane).
    poles_s : tuple of complex
        The same poles in the s-plane, rad/s.
    settling_time_s : float
        Estimated 2 % settling time from the slowest pole.
    rate_hz : float or None
        Loop rate of the discrete check, None for continuous.
    stable : bool
        Always True for a returned result.
    checks : tuple of Check
        Every check that ran, in order.
    model : LinearModel
        The model the gains were checked on.

    """

    K: tuple[float, float, float, float]
    mode: Literal["balance", "position_hold"]
    poles: tuple[complex, ...]
    poles_s: tuple[complex, ...]
    settling_time_s: float
    rate_hz: float | None
    stable: bool
    checks: tuple[Check, ...]
    model: LinearModel


class _Checks:
    """Collects passed checks; ``fail`` raises the one-line DesignError."""

    def __init__(self) -> None:
        self.items: list[Check] = []

    def ok(self, name: str, detail: str) -> None:
        self.items.append(Check(name, True, detail))
        logger.debug("design check passed: %s: %s", name, detail)

    def fail(self, name: str, detail: str) -> DesignError:
        logger.info("design check failed: %s: %s", name, detail)
        return DesignError(detail)


def _check_rate(rate_hz: float | None, checks: _Checks) -> float | None:
    """The sample time for a discrete design, or None."""
    if rate_hz is None:
        return None
    if not math.isfinite(rate_hz) or rate_hz <= 0.0:
        raise checks.fail("loop rate", f"loop rate {rate_hz} Hz must be finite and > 0")
    lo, hi = param_bounds("loop_hz")
    if not lo <= rate_hz <= hi:
        raise checks.fail(
            "loop rate",
            f"loop rate {rate_hz:g} Hz is outside the firmware's loop_hz bounds [{lo:g}, {hi:g}]",
        )
    checks.ok("loop rate", f"discrete design at {rate_hz:g} Hz (dt = {1.0 / rate_hz:.6g} s)")
    return 1.0 / rate_hz


def _discretise(model: LinearModel, dt_s: float | None) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of the model, zero-order-hold sampled when ``dt_s`` is given."""
    if dt_s is None:
        return np.asarray(model.A, dtype=np.float64), np.asarray(model.B, dtype=np.float64)
    sampled = control.c2d(model.to_ss(), dt_s, method="zoh")
    return np.asarray(sampled.A, dtype=np.float64), np.asarray(sampled.B, dtype=np.float64)


def _s_plane(poles: ComplexArray, dt_s: float | None) -> ComplexArray:
    """Poles mapped to the s-plane (``log(z) / dt`` for discrete poles)."""
    if dt_s is None:
        return poles
    with np.errstate(divide="ignore"):
        # A deadbeat pole z = 0 maps to -inf: infinitely fast, still stable.
        return np.asarray(np.log(poles.astype(np.complex128)) / dt_s, dtype=np.complex128)


def _settling_time_s(poles_s: ComplexArray) -> float:
    """2 % settling time of the slowest mode: ``ln(1/0.02) / sigma_min``."""
    sigma_min = float(np.min(-poles_s.real))
    return math.log(1.0 / SETTLING_FRACTION) / sigma_min


def _fmt_pole(pole: complex) -> str:
    # Round-off leaves an exact zero pole at ~1e-15: show it as the 0 it is.
    real = 0.0 if abs(pole.real) < 1e-9 else pole.real
    if abs(pole.imag) < 1e-9:
        return f"{real:.6g}"
    return f"{real:.6g}{pole.imag:+.6g}j"


def _require_stable(
    poles: ComplexArray,
    poles_s: ComplexArray,
    model: LinearModel,
    checks: _Checks,
    hint: str = "",
) -> None:
    worst = int(np.argmax(poles_s.real))
    worst_re = float(poles_s.real[worst])
    if not worst_re < -STABILITY_MARGIN_RAD_S:
        detail = (
            f"closed loop is not asymptotically stable: pole {_fmt_pole(complex(poles[worst]))} "
            f"(s-plane real part {0.0 if abs(worst_re) < 1e-9 else worst_re:.3g} rad/s)"
        )
        raise checks.fail("closed loop stable", detail + (f"; {hint}" if hint else ""))
    checks.ok(
        "closed loop stable",
        f"slowest pole real part {worst_re:.6g} rad/s < -{STABILITY_MARGIN_RAD_S:g} "
        f"({model.kind} model, {model.n_states} states)",
    )


def _require_stabilisable(
    a: FloatArray, b: FloatArray, dt_s: float | None, checks: _Checks
) -> None:
    """PBH test: ``rank [A - lambda I, B] = n`` for every eigenvalue not strictly stable."""
    n = a.shape[0]
    eigenvalues = np.linalg.eigvals(a)
    for lam in eigenvalues:
        unstable = (
            lam.real >= -STABILITY_MARGIN_RAD_S
            if dt_s is None
            else abs(lam) >= math.exp(-STABILITY_MARGIN_RAD_S * dt_s)
        )
        if not unstable:
            continue
        pbh = np.hstack([a - lam * np.eye(n), b])
        if np.linalg.matrix_rank(pbh) < n:
            raise checks.fail(
                "(A, B) stabilisable",
                f"(A, B) is not stabilisable: the mode at {_fmt_pole(complex(lam))} "
                "cannot be moved by u",
            )
    checks.ok("(A, B) stabilisable", "PBH rank test passed for every non-stable mode")


def _weights(
    q: Sequence[float], r: float, model: LinearModel, checks: _Checks
) -> tuple[tuple[float, ...], float]:
    q_values = tuple(float(v) for v in q)
    if len(q_values) != model.n_states:
        raise checks.fail(
            "weights",
            f"Q needs {model.n_states} diagonal weights for the {model.kind} model "
            f"({', '.join(model.weight_fields)}), got {len(q_values)}",
        )
    r_value = float(r)
    bad = [
        (n, v) for n, v in zip(model.weight_fields, q_values, strict=True) if not math.isfinite(v)
    ]
    if bad or not math.isfinite(r_value):
        name, value = bad[0] if bad else ("r", r_value)
        raise checks.fail("weights finite", f"weight {name} = {value} is not finite")
    checks.ok("weights finite", "every weight is finite")
    eig_min = float(np.min(np.linalg.eigvalsh(np.diag(q_values))))
    if eig_min < 0.0:
        name, value = min(zip(model.weight_fields, q_values, strict=True), key=lambda item: item[1])
        raise checks.fail(
            "Q positive semidefinite", f"Q is not positive semidefinite: {name} = {value:g} < 0"
        )
    checks.ok("Q positive semidefinite", f"smallest eigenvalue of Q = {eig_min:g} >= 0")
    if not r_value > 0.0:
        raise checks.fail("R > 0", f"R = {r_value:g} must be > 0")
    checks.ok("R > 0", f"R = {r_value:g}")
    details = [
        check_in_bounds(n, v, what="weight")
        for n, v in zip(model.weight_fields, q_values, strict=True)
    ]
    details.append(check_in_bounds("r", r_value, what="weight"))
    checks.ok("weights in firmware bounds", "; ".join(details))
    return q_values, r_value


def _require_gains_in_bounds(k: Sequence[float], fields: Sequence[str], checks: _Checks) -> None:
    details = []
    for name, value in zip(fields, k, strict=True):
        try:
            details.append(check_in_bounds(name, value, what="gain"))
        except DesignError as exc:
            raise checks.fail("K in firmware bounds", str(exc)) from None
    checks.ok("K in firmware bounds", "; ".join(details))


def _unweighted_hint(model: LinearModel, q: Sequence[float]) -> str:
    """Why a design can be marginal: an unweighted integrator (the position x)."""
    if model.kind == "full" and q[0] == 0.0:
        return (
            "q_x = 0 leaves the position x uncontrolled (its pole stays at 0, the robot drifts); "
            "weight q_x > 0, or use the 2-state paper mode"
        )
    return ""


def design_lqr(
    q: Sequence[float],
    r: float,
    *,
    model: LinearModel | None = None,
    rate_hz: float | None = None,
    initial_tilt_deg: float = DEFAULT_INITIAL_TILT_DEG,
) -> LqrDesign:
    r"""Design LQR gains ``u = -K x`` for the paper's model and validate them.

    Continuous (as the paper) it minimises

    .. math:: J = \int_0^\infty (x^T Q x + R u^2)\, dt, \qquad Q = \mathrm{diag}(q)

    with ``control.lqr``. With ``rate_hz`` the model is sampled with a
    zero-order hold (``control.c2d``) and ``control.dlqr`` minimises the
    firmware's running sum :math:`\sum_k (x_k^T Q x_k + R u_k^2)\, \Delta t`
    (weights ``Q dt``, ``R dt``), so ``cost_x0`` is what the robot's J would
    read without noise.

    Parameters
    ----------
    q : sequence of float, length n
        Diagonal of ``Q``: ``(q_phi, q_phidot)`` for the 2-state model (the
        paper's Q11, Q22), ``(q_x, q_xdot, q_phi, q_phidot)`` for the 4-state one.
    r : float
        Input weight ``R`` (u in N).
    model : LinearModel, optional
        Model to design for; by default the paper's reduced model for 2
        weights and the full model (Table 1, default friction) for 4.
    rate_hz : float, optional
        Loop rate for a discrete design; must lie in the firmware's
        ``loop_hz`` bounds. None (default): continuous.
    initial_tilt_deg : float, optional
        ``phi0`` of ``x0`` for ``cost_x0``; default 5 deg.

    Returns
    -------
    LqrDesign

    Raises
    ------
    DesignError
        With the reason, when a weight is not finite, ``Q`` is not positive
        semidefinite, ``R <= 0``, a weight or ``rate_hz`` lies outside the
        firmware's bounds, the model is not finite, ``(A, B)`` is not
        stabilisable, the Riccati equation has no stabilising solution, the
        closed loop is not asymptotically stable, or a gain lies outside the
        firmware's bounds (``k_x``, ``k_xdot``, ``k_phi``, ``k_phidot``).

    See Also
    --------
    validate_gains : the same gate for gains typed in by hand.
    control.lqr, control.dlqr

    Examples
    --------
    The paper's chosen design (Table 3, last row):

    >>> design = design_lqr((1650.0, 25.0), 3.0)
    >>> [round(k, 4) for k in design.K]
    [29.6942, 4.1158]
    >>> design.stable
    True

    """
    checks = _Checks()
    if model is None:
        if len(q) not in (2, 4):
            raise checks.fail(
                "weights",
                "Q needs 2 (q_phi, q_phidot) or 4 (q_x, q_xdot, q_phi, q_phidot) diagonal "
                f"weights, got {len(q)}",
            )
        model = model_for_states(len(q))
    q_values, r_value = _weights(q, r, model, checks)
    if not math.isfinite(initial_tilt_deg):
        raise checks.fail("initial tilt", f"initial tilt {initial_tilt_deg} deg is not finite")
    dt_s = _check_rate(rate_hz, checks)
    if not (np.all(np.isfinite(model.A)) and np.all(np.isfinite(model.B))):
        raise checks.fail("model finite", "the model's A or B has a non-finite entry")
    checks.ok("model finite", f"{model.kind} model, {model.n_states} states")
    a, b = _discretise(model, dt_s)
    _require_stabilisable(a, b, dt_s, checks)

    q_matrix = np.diag(q_values)
    try:
        if dt_s is None:
            gain, riccati, poles = control.lqr(a, b, q_matrix, r_value)
        else:
            gain, riccati, poles = control.dlqr(a, b, q_matrix * dt_s, r_value * dt_s)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # python-control's ControlArgument/ControlDimension derive from these.
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        hint = _unweighted_hint(model, q_values)
        raise checks.fail(
            "Riccati solved",
            f"the Riccati equation has no stabilising solution ({message})"
            + (f"; {hint}" if hint else ""),
        ) from None
    checks.ok("Riccati solved", "control.dlqr" if dt_s is not None else "control.lqr")

    k_row = np.asarray(gain, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(k_row)):
        raise checks.fail("K finite", f"K = {k_row.tolist()} is not finite")
    checks.ok("K finite", "every gain is finite")

    poles_arr = np.asarray(poles, dtype=np.complex128).reshape(-1)
    poles_s = _s_plane(poles_arr, dt_s)
    _require_stable(poles_arr, poles_s, model, checks, _unweighted_hint(model, q_values))
    _require_gains_in_bounds(k_row.tolist(), model.gain_fields, checks)

    closed = control.ss(a - b @ k_row.reshape(1, -1), b, np.eye(model.n_states), 0.0, dt_s or 0)
    wn, zeta, _ = control.damp(closed, doprint=False)

    riccati_arr = np.asarray(riccati, dtype=np.float64)
    x0 = np.zeros(model.n_states)
    x0[model.states.index("phi_rad")] = math.radians(initial_tilt_deg)
    cost_x0 = float(x0 @ riccati_arr @ x0)

    return LqrDesign(
        K=tuple(float(v) for v in k_row),
        gain_fields=model.gain_fields,
        states=model.states,
        q=q_values,
        r=r_value,
        rate_hz=None if rate_hz is None else float(rate_hz),
        poles=tuple(complex(p) for p in poles_arr),
        poles_s=tuple(complex(p) for p in poles_s),
        damping=tuple(float(z) for z in np.asarray(zeta).reshape(-1)),
        natural_freq_rad_s=tuple(float(w) for w in np.asarray(wn).reshape(-1)),
        settling_time_s=_settling_time_s(poles_s),
        initial_tilt_deg=float(initial_tilt_deg),
        cost_x0=cost_x0,
        P=tuple(tuple(float(v) for v in row) for row in riccati_arr),
        stable=True,
        checks=tuple(checks.items),
        model=model,
    )


def validate_gains(
    k: Sequence[float],
    *,
    model: LinearModel | None = None,
    rate_hz: float | None = None,
) -> GainCheck:
    """Check gains typed in by hand before anything is sent to the robot.

    Parameters
    ----------
    k : sequence of 4 float
        ``(k_x, k_xdot, k_phi, k_phidot)`` of ``u = -K x`` (the PARAMS gains).
    model : LinearModel, optional
        Nominal model. By default the gains choose: ``k_x = k_xdot = 0`` is
        the paper's 2-state law, checked on the reduced model (its position
        is not controlled by design); otherwise the full model (Table 1,
        default friction). A reduced model refuses nonzero position gains; a
        full model requires asymptotic stability of all four states, which
        the paper's law cannot give (its position pole stays at 0).
    rate_hz : float, optional
        Also check the loop sampled at this rate (zero-order hold).

    Returns
    -------
    GainCheck

    Raises
    ------
    DesignError
        With the reason, when a gain is not finite or outside the firmware's
        bounds, position gains are given for the reduced model, or the
        closed loop of the nominal model is not asymptotically stable.

    Examples
    --------
    >>> validate_gains((0.0, 0.0, 29.6942, 4.1158)).mode
    'balance'

    """
    checks = _Checks()
    values = tuple(float(v) for v in k)
    fields = ("k_x", "k_xdot", "k_phi", "k_phidot")
    if len(values) != 4:
        raise checks.fail("gains", f"K needs 4 gains ({', '.join(fields)}), got {len(values)}")
    for name, value in zip(fields, values, strict=True):
        if not math.isfinite(value):
            raise checks.fail("K finite", f"gain {name} = {value} is not finite")
    checks.ok("K finite", "every gain is finite")
    _require_gains_in_bounds(values, fields, checks)

    position_gains = values[0] != 0.0 or values[1] != 0.0
    if model is None:
        model = model_for_states(4) if position_gains else reduced_model()
    if model.kind == "reduced" and position_gains:
        raise checks.fail(
            "mode",
            "position gains k_x, k_xdot need the 4-state model; the reduced model has no x",
        )
    mode: Literal["balance", "position_hold"] = (
        "balance" if model.kind == "reduced" else "position_hold"
    )
    checks.ok("mode", f"{mode}: checked on the {model.kind} model ({model.n_states} states)")

    k_model = np.array(values[2:] if model.kind == "reduced" else values, dtype=np.float64)
    dt_s = _check_rate(rate_hz, checks)
    a, b = _discretise(model, dt_s)
    poles = np.linalg.eigvals(a - b @ k_model.reshape(1, -1)).astype(np.complex128)
    poles_s = _s_plane(poles, dt_s)
    hint = ""
    if model.kind == "full" and values[0] == 0.0:
        hint = "k_x = 0 leaves the position x uncontrolled (the paper's mode drifts)"
    _require_stable(poles, poles_s, model, checks, hint)
    return GainCheck(
        K=(values[0], values[1], values[2], values[3]),
        mode=mode,
        poles=tuple(complex(p) for p in poles),
        poles_s=tuple(complex(p) for p in poles_s),
        settling_time_s=_settling_time_s(poles_s),
        rate_hz=None if rate_hz is None else float(rate_hz),
        stable=True,
        checks=tuple(checks.items),
        model=model,
    )
