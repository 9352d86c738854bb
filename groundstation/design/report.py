"""The ``groundstation design`` command's output: a rich table or one JSON object.

This module owns how a design is shown and how the command's options
override a robot file's ``[control]`` weights; the design itself comes from
:mod:`groundstation.design.lqr` on the model of
:mod:`groundstation.design.robot_design`. A failing design raises
:class:`~groundstation.errors.DesignError` and a bad robot file
:class:`~groundstation.errors.RobotFileError`, which the CLI turns into its
one-line error and exit code 1.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, replace
from pathlib import Path

from rich.console import Console
from rich.table import Table

from groundstation.design.lqr import LqrDesign, design_lqr
from groundstation.design.model import Dynamics
from groundstation.design.robot_design import robot_model, robot_states, robot_weights
from groundstation.errors import DesignError
from groundstation.robot import Robot, load_robot

__all__ = ["design_to_dict", "run_design_command"]


def _pair(value: complex) -> list[float]:
    return [value.real, value.imag]


def design_to_dict(design: LqrDesign, robot: Robot | None = None) -> dict[str, object]:
    """A JSON-ready view of a design.

    Complex poles are ``[re, im]`` pairs. ``poles`` are in the s-plane
    (rad/s) for a continuous design and in the z-plane for a discrete one;
    ``poles_s`` are always in the s-plane.

    Parameters
    ----------
    design : LqrDesign
        A design from :func:`~groundstation.design.lqr.design_lqr`.
    robot : Robot, optional
        The robot file it was designed from.

    Returns
    -------
    dict
        Keys: ``states`` (2 or 4), ``state_names``, ``gain_fields``, ``K``
        (list of floats in state order), ``gains`` (all four PARAMS gains by
        name, 0 where the model has no such state), ``q``, ``weights`` (by
        PARAMS name), ``r``, ``rate_hz``, ``discrete``, ``poles``,
        ``poles_s``, ``damping``, ``natural_freq_rad_s``,
        ``settling_time_s``, ``initial_tilt_deg``, ``cost_x0``, ``P``,
        ``stable``, ``checks`` (list of ``{name, passed, detail}``), ``model``
        (``kind``, ``dynamics``, ``A``, ``B``, ``plant``), ``model_name``
        (``"wheeled"`` or ``"cart"``), and with a robot ``robot_name`` and
        ``robot_file``.

    """
    model = design.model
    robot_keys: dict[str, object] = (
        {} if robot is None else {"robot_name": robot.name, "robot_file": str(robot.path)}
    )
    return robot_keys | {
        "model_name": model.dynamics,
        "states": model.n_states,
        "state_names": list(design.states),
        "gain_fields": list(design.gain_fields),
        "K": list(design.K),
        "gains": design.gains,
        "q": list(design.q),
        "weights": dict(zip(model.weight_fields, design.q, strict=True)) | {"r": design.r},
        "r": design.r,
        "rate_hz": design.rate_hz,
        "discrete": design.discrete,
        "poles": [_pair(p) for p in design.poles],
        "poles_s": [_pair(p) for p in design.poles_s],
        "damping": list(design.damping),
        "natural_freq_rad_s": list(design.natural_freq_rad_s),
        "settling_time_s": design.settling_time_s,
        "initial_tilt_deg": design.initial_tilt_deg,
        "cost_x0": design.cost_x0,
        "P": [list(row) for row in design.P],
        "stable": design.stable,
        "checks": [asdict(c) for c in design.checks],
        "model": {
            "kind": model.kind,
            "dynamics": model.dynamics,
            "A": model.A.tolist(),
            "B": model.B.tolist(),
            "plant": asdict(model.plant),
        },
    }


def _fmt_complex(value: complex) -> str:
    if abs(value.imag) < 1e-12:
        return f"{value.real:.4f}"
    return f"{value.real:.4f} {'+' if value.imag >= 0 else '-'} {abs(value.imag):.4f}j"


def _render(design: LqrDesign, robot: Robot, console: Console) -> None:
    kind = f"discrete at {design.rate_hz:g} Hz" if design.rate_hz else "continuous"
    table = Table(
        title=f"LQR design for robot {robot.name!r}: {design.model.dynamics} model "
        f"({design.model.n_states} states), {kind}"
    )
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for name, weight in zip(design.model.weight_fields, design.q, strict=True):
        table.add_row(f"weight {name}", f"{weight:g}")
    table.add_row("weight r", f"{design.r:g}")
    for name, gain in zip(design.gain_fields, design.K, strict=True):
        table.add_row(f"K {name}", f"{gain:.4f}")
    plane = "z" if design.discrete else "s"
    for i, (pole, zeta, wn) in enumerate(
        zip(design.poles, design.damping, design.natural_freq_rad_s, strict=True)
    ):
        table.add_row(
            f"pole {i + 1} ({plane})",
            f"{_fmt_complex(pole)}  (zeta {zeta:.3f}, wn {wn:.3f} rad/s)",
        )
    table.add_row("settling time (2 %, slowest pole)", f"{design.settling_time_s:.3f} s")
    table.add_row(f"J* = x0'Px0 (phi0 = {design.initial_tilt_deg:g} deg)", f"{design.cost_x0:.4f}")
    table.add_row("stable", "yes" if design.stable else "NO")
    console.print(table)
    checks = Table(title="checks")
    checks.add_column("check")
    checks.add_column("result")
    checks.add_column("detail")
    for check in design.checks:
        checks.add_row(check.name, "pass" if check.passed else "FAIL", check.detail)
    console.print(checks)


def _weights(
    robot: Robot,
    n_states: int,
    *,
    q11: float | None,
    q22: float | None,
    r: float | None,
    qx: float | None,
    qxdot: float | None,
) -> tuple[tuple[float, ...], float]:
    """The file's ``Q`` diagonal and ``R``, each replaced by its option when given.

    For 4 states without position weights in the file: the gentle preset's ``q_x``, ``q_xdot``.
    """
    file_q, file_r = robot_weights(robot, n_states)
    given = (qx, qxdot, q11, q22) if n_states == 4 else (q11, q22)
    q = tuple(f if g is None else g for f, g in zip(file_q, given, strict=True))
    return q, file_r if r is None else r


def run_design_command(
    *,
    as_json: bool,
    robot_path: Path | None = None,
    model: Dynamics = "wheeled",
    q11: float | None = None,
    q22: float | None = None,
    r: float | None = None,
    rate_hz: float | None = None,
    states: int | None = None,
    qx: float | None = None,
    qxdot: float | None = None,
    b: float | None = None,
    tilt_deg: float = 5.0,
) -> None:
    """Design, validate and print: the body of ``groundstation design``.

    Parameters
    ----------
    as_json : bool
        Print one JSON object (see :func:`design_to_dict`) instead of tables.
    robot_path : pathlib.Path, optional
        The robot file; default the paper's robot
        (:data:`~groundstation.robot.DEFAULT_ROBOT_FILE`).
    model : {"wheeled", "cart"}, optional
        The wheeled robot (default) or the paper's cart-pendulum on the
        file's numbers (which reproduces the paper's Tables 2 and 3).
    q11, q22 : float, optional
        Weights on ``phi`` and ``phi_dot`` (the paper's Q(1,1), Q(2,2));
        default the file's ``[control]``.
    r : float, optional
        Input weight R; default the file's.
    rate_hz : float or None
        Discrete design at this loop rate; None for continuous (the paper).
    states : {2, 4}, optional
        2: ``[phi, phi_dot]``; 4: with ``x`` and ``x_dot``. Default 4 when
        the file weights position (``q_x`` or ``q_xdot`` > 0), else 2.
    qx, qxdot : float, optional
        Weights on ``x`` and ``x_dot`` (4 states only); default the file's,
        or the gentle preset
        (:data:`~groundstation.design.lqr.POSITION_HOLD_WEIGHTS`) when the
        file has none.
    b : float, optional
        Rolling friction in N s/m (4 states only); default the file's
        ``base.friction_n_s_per_m``.
    tilt_deg : float, optional
        Initial tilt for ``x0'Px0``.

    Raises
    ------
    DesignError
        For a design that must not be sent, or options that do not fit ``states``.
    RobotFileError
        For a robot file that cannot be read or describes no real robot.

    """
    if states is not None and states not in (2, 4):
        raise DesignError(f"--states must be 2 or 4, not {states}")
    robot = load_robot(robot_path)
    n_states = robot_states(robot) if states is None else states
    if n_states == 2:
        extra = [
            name for name, v in (("--q-x", qx), ("--q-xdot", qxdot), ("--b", b)) if v is not None
        ]
        if extra:
            raise DesignError(f"{', '.join(extra)} only applies to the 4-state model (--states 4)")
    q, r_value = _weights(robot, n_states, q11=q11, q22=q22, r=r, qx=qx, qxdot=qxdot)
    plant_robot = (
        robot if b is None else replace(robot, base=replace(robot.base, friction_n_s_per_m=b))
    )
    design = design_lqr(
        q,
        r_value,
        model=robot_model(plant_robot, n_states, model),
        rate_hz=rate_hz,
        initial_tilt_deg=tilt_deg,
    )
    if as_json:
        sys.stdout.write(json.dumps(design_to_dict(design, robot)) + "\n")
    else:
        _render(design, robot, Console())
