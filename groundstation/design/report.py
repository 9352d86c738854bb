"""The ``groundstation design`` command's output: a rich table or one JSON object.

This module owns how a design is shown; the design itself comes from
:mod:`groundstation.design.lqr`. A failing design raises
:class:`~groundstation.errors.DesignError`, which the CLI turns into its
one-line error and exit code 1.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, replace

from rich.console import Console
from rich.table import Table

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, LqrDesign, design_lqr
from groundstation.design.model import PAPER_PLANT, model_for_states
from groundstation.errors import DesignError

__all__ = ["design_to_dict", "run_design_command"]


def _pair(value: complex) -> list[float]:
    return [value.real, value.imag]


def design_to_dict(design: LqrDesign) -> dict[str, object]:
    """A JSON-ready view of a design.

    Complex poles are ``[re, im]`` pairs. ``poles`` are in the s-plane
    (rad/s) for a continuous design and in the z-plane for a discrete one;
    ``poles_s`` are always in the s-plane.

    Parameters
    ----------
    design : LqrDesign
        A design from :func:`~groundstation.design.lqr.design_lqr`.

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
        (``kind``, ``A``, ``B``, ``plant``).

    """
    model = design.model
    return {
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
            "A": model.A.tolist(),
            "B": model.B.tolist(),
            "plant": asdict(model.plant),
        },
    }


def _fmt_complex(value: complex) -> str:
    if abs(value.imag) < 1e-12:
        return f"{value.real:.4f}"
    return f"{value.real:.4f} {'+' if value.imag >= 0 else '-'} {abs(value.imag):.4f}j"


def _render(design: LqrDesign, console: Console) -> None:
    kind = f"discrete at {design.rate_hz:g} Hz" if design.rate_hz else "continuous"
    table = Table(
        title=f"LQR design: {design.model.kind} model ({design.model.n_states} states), {kind}"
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


def run_design_command(
    *,
    q11: float,
    q22: float,
    r: float,
    rate_hz: float | None,
    as_json: bool,
    states: int = 2,
    qx: float | None = None,
    qxdot: float | None = None,
    b: float | None = None,
    tilt_deg: float = 5.0,
) -> None:
    """Design, validate and print: the body of ``groundstation design``.

    Parameters
    ----------
    q11, q22 : float
        Weights on ``phi`` and ``phi_dot`` (the paper's Q(1,1), Q(2,2)).
    r : float
        Input weight R.
    rate_hz : float or None
        Discrete design at this loop rate; None for continuous (the paper).
    as_json : bool
        Print one JSON object (see :func:`design_to_dict`) instead of tables.
    states : {2, 4}, optional
        2: the paper's reduced model; 4: the full model of eq. (15) with friction.
    qx, qxdot : float, optional
        Weights on ``x`` and ``x_dot`` (4 states only); default
        :data:`~groundstation.design.lqr.POSITION_HOLD_WEIGHTS`.
    b : float, optional
        Cart friction in N s/m (4 states only); default
        :data:`~groundstation.design.model.DEFAULT_FRICTION_N_S_PER_M`.
    tilt_deg : float, optional
        Initial tilt for ``x0'Px0``.

    Raises
    ------
    DesignError
        For a design that must not be sent, or options that do not fit ``states``.

    """
    if states == 2:
        extra = [
            name for name, v in (("--qx", qx), ("--qxdot", qxdot), ("--b", b)) if v is not None
        ]
        if extra:
            raise DesignError(f"{', '.join(extra)} only apply to the 4-state model (--states 4)")
        q: tuple[float, ...] = (q11, q22)
        plant = PAPER_PLANT
    elif states == 4:
        q = (
            POSITION_HOLD_WEIGHTS[0] if qx is None else qx,
            POSITION_HOLD_WEIGHTS[1] if qxdot is None else qxdot,
            q11,
            q22,
        )
        plant = PAPER_PLANT if b is None else replace(PAPER_PLANT, b=b)
    else:
        raise DesignError(f"--states must be 2 or 4, not {states}")
    design = design_lqr(
        q, r, model=model_for_states(states, plant), rate_hz=rate_hz, initial_tilt_deg=tilt_deg
    )
    if as_json:
        sys.stdout.write(json.dumps(design_to_dict(design)) + "\n")
    else:
        _render(design, Console())
