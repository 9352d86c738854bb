r"""The identified plant written back as a robot file.

``a21`` and ``b2`` do not determine every mass and inertia of the wheeled model: two
numbers cannot give the five of the body and base. The choice here keeps what can be
weighed and measured with a ruler (the masses ``M`` and ``m``, the wheels, the motors
and gearbox: hence ``a`` and the rotors' terms) and solves for the two that cannot,
the body's centre-of-mass height ``l`` and its inertia ``I``. With
``a = M + m + (J_w + 2 G^2 J_r) / r^2``, ``c = m l - k_1``, ``d = I + m l^2 + k_2``
(``k_1 = 2 G (G - 1) J_r / r``, ``k_2 = 2 (G - 1)^2 J_r``) and ``D = a d - c^2``,
the model's

.. math:: a_{21} = \frac{a m g l}{D}, \qquad b_2 = \frac{c + a r}{D}

give ``a21 / b2 = a m g l / (m l - k_1 + a r)``, linear in ``l``:

.. math:: l = \frac{a_{21} (a r - k_1)}{m (a g b_2 - a_{21})},
          \qquad D = \frac{c + a r}{b_2}, \qquad I = \frac{D + c^2}{a} - m l^2 - k_2 .

The body's height grows to ``l`` when the identified centre of mass lies above the
file's top (the loader refuses a centre of mass above the body). The Coulomb friction
identified goes into ``[motor] coulomb_friction_n_m``. Everything else, comments
included, is the file's text unchanged; the name gets ``_identified``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from groundstation.design.model import WheeledParams
from groundstation.identify.data import IdentifyError
from groundstation.robot import GRAVITY_M_S2, Robot, parse_robot

__all__ = ["BodyFromPlant", "body_from_plant", "identified_robot_text", "write_identified_robot"]


@dataclass(frozen=True, slots=True)
class BodyFromPlant:
    """The body's centre-of-mass height (m) and inertia (kg m^2) that give a21 and b2."""

    com_height_m: float
    inertia_kg_m2: float


def body_from_plant(robot: Robot, a21: float, b2: float) -> BodyFromPlant:
    """Solve the file's wheeled model for ``l`` and ``I`` at the identified ``a21``, ``b2``.

    Raises
    ------
    IdentifyError
        No positive ``l`` and ``I`` give them with this file's masses, wheels and motors.

    """
    p = WheeledParams.from_robot(robot)
    m, g, r = p.body_base.m, GRAVITY_M_S2, p.r
    a = p.a
    k1 = 2.0 * p.G * (p.G - 1.0) * p.J_r / r
    k2 = 2.0 * (p.G - 1.0) ** 2 * p.J_r
    den = m * (a * g * b2 - a21)
    l = a21 * (a * r - k1) / den if den > 0.0 else math.nan  # noqa: E741 (the model's symbol)
    if not (l > 0.0):
        raise IdentifyError(
            f"a21 = {a21:.4g} and b2 = {b2:.4g} need a centre of mass at or below the axle "
            f"with this file's masses (m = {m:g} kg, a = {a:.4g} kg): check the masses"
        )
    c = m * l - k1
    det = (c + a * r) / b2
    inertia = (det + c * c) / a - m * l * l - k2
    if not (inertia > 0.0):
        raise IdentifyError(
            f"a21 = {a21:.4g} and b2 = {b2:.4g} need a negative body inertia "
            f"({inertia:.3g} kg m^2) with this file's masses: check the masses and wheels"
        )
    return BodyFromPlant(com_height_m=l, inertia_kg_m2=inertia)


def _set_key(text: str, table: str, key: str, value: str, why: str) -> str:
    """Replace ``key = ...`` inside ``[table]`` of a TOML text; ``why`` becomes its comment."""
    header = re.search(rf"^\[{re.escape(table)}\][ \t]*(#.*)?$", text, re.MULTILINE)
    if header is None:
        raise IdentifyError(f"the robot file has no [{table}] table")
    end = re.search(r"^\[", text[header.end() :], re.MULTILINE)
    stop = header.end() + end.start() if end else len(text)
    section = text[header.end() : stop]
    line = re.compile(
        rf"^{re.escape(key)}[ \t]*=[ \t]*(?P<value>[^#\n]*?)(?P<gap>[ \t]*)(?P<comment>#.*)?$",
        re.MULTILINE,
    )
    found = line.search(section)
    if found is None:
        raise IdentifyError(f"the robot file has no {table}.{key}")
    old = found.group("value")
    column = found.start("gap") - found.start() + len(found.group("gap"))  # keep comments aligned
    start = f"{key} = {value}"
    new_line = f"{start.ljust(max(column, len(start) + 1))}# {why} (the file had {old})"
    section = section[: found.start()] + new_line + section[found.end() :]
    return text[: header.end()] + section + text[stop:]


def identified_robot_text(
    robot: Robot, a21: float, b2: float, coulomb_motor_n_m: float | None
) -> str:
    """The file's text with the body solved for ``a21``, ``b2`` (and the friction)."""
    body = body_from_plant(robot, a21, b2)
    text = robot.toml_text
    text = re.sub(
        r'^(name[ \t]*=[ \t]*)"([^"]*)"',
        lambda mt: f'{mt.group(1)}"{mt.group(2)}_identified"',
        text,
        count=1,
        flags=re.MULTILINE,
    )
    solved = f"solved for the identified a21 = {a21:.4g}, b2 = {b2:.4g}"
    text = _set_key(text, "body", "com_height_m", f"{body.com_height_m:.6g}", solved)
    text = _set_key(text, "body", "inertia_kg_m2", f"{body.inertia_kg_m2:.6g}", solved)
    if body.com_height_m > robot.body.height_m:
        text = _set_key(
            text, "body", "height_m", f"{body.com_height_m:.6g}", "raised to the centre of mass"
        )
    if coulomb_motor_n_m is not None and coulomb_motor_n_m >= 0.0:
        text = _set_key(
            text, "motor", "coulomb_friction_n_m", f"{coulomb_motor_n_m:.6g}", "identified"
        )
    return text


def write_identified_robot(
    robot: Robot, a21: float, b2: float, coulomb_motor_n_m: float | None, out: Path
) -> Robot:
    """Write the identified robot file to ``out`` (checked by the loader first).

    Raises
    ------
    IdentifyError
        The solved body is not physical, or the loader refuses the result (the
        message says which key).

    """
    text = identified_robot_text(robot, a21, b2, coulomb_motor_n_m)
    try:
        written = parse_robot(text, path=out.resolve())
    except ValueError as exc:
        raise IdentifyError(f"the identified robot file would be refused: {exc}") from None
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise IdentifyError(f"cannot write {out}: {exc.strerror or exc}") from None
    return written
