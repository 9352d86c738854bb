"""Reading and validating a robot file: TOML in, a :class:`Robot` or one line of why not.

The schema is the dataclasses of :mod:`groundstation.robot._types`: their
field names are the keys, their annotations the types (``float`` takes a
TOML integer too, a boolean is never a number, a dataclass is a sub-table)
and their metadata the range each value must lie in (or, for a name, the
names it may be). A field with a default is an optional key. On top of that
come the checks that relate keys (a centre of mass inside the body, wheels no
heavier than the base, a battery above the driver's drop, a divider the ADC
can read) and, last, whether the motors can hold the robot (:mod:`groundstation.robot._physics`).
The first problem found is raised as :class:`RobotFileError`, whose message is
one line naming the file, the key and the problem.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

from groundstation.errors import RobotFileError
from groundstation.robot._physics import hold_check
from groundstation.robot._types import (
    Base,
    Battery,
    Body,
    Control,
    Driver,
    Encoder,
    Imu,
    Motor,
    Range,
    Robot,
    Sim,
    Wiring,
)

__all__ = ["DEFAULT_ROBOT_FILE", "load_robot", "parse_robot", "robot_as_dict"]

DEFAULT_ROBOT_FILE = Path(__file__).resolve().parent.parent / "robots" / "paper.toml"
"""The paper's robot on its real drive, shipped with the package."""

_TABLES: dict[str, type[Any]] = {
    "body": Body,
    "base": Base,
    "motor": Motor,
    "driver": Driver,
    "battery": Battery,
    "encoder": Encoder,
    "imu": Imu,
    "control": Control,
}
"""The required tables, in the order they are checked."""

_OPTIONAL_TABLES: dict[str, type[Any]] = {"sim": Sim, "wiring": Wiring}

_ADC_REFERENCE_V = 5.0
"""The ATmega328P's ADC reference (AVcc): the divider must bring the battery below it."""


class _Problem(Exception):
    """One problem in a file, before the file's name is put in front of it."""


_TYPE_NAMES: tuple[tuple[type[Any], str], ...] = (
    (bool, "a boolean"),  # before int: a TOML boolean is a Python int too
    (int, "an integer"),
    (float, "a float"),
    (str, "a string"),
    (dict, "a table"),
    (list, "an array"),
)


def _type_name(value: object) -> str:
    for cls, name in _TYPE_NAMES:
        if isinstance(value, cls):
            return name
    return f"a {type(value).__name__}"  # TOML dates and times


def _show(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float | int):
        return f"{value:g}"
    return repr(value)


def _unknown(table: str | None, key: str, known: list[str]) -> _Problem:
    full = key if table is None else f"{table}.{key}"
    where = "the file" if table is None else f"[{table}]"
    close = difflib.get_close_matches(key, known, n=1)
    if close:
        hint = f"did you mean {close[0] if table is None else f'{table}.{close[0]}'}?"
    elif known:
        hint = f"{where} has: {', '.join(known)}"
    else:
        hint = f"{where} has no keys yet"
    return _Problem(f"unknown key {full} ({hint})")


def _number(key: str, value: object, annotation: type[Any], rule: Range) -> float | int:
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Problem(f"{key} = {_show(value)} must be an integer, not {_type_name(value)}")
        number: float | int = value
    else:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _Problem(f"{key} = {_show(value)} must be a number, not {_type_name(value)}")
        number = float(value)
        if not math.isfinite(number):
            raise _Problem(f"{key} = {_show(value)} is not finite")
    if not rule.contains(number):
        raise _Problem(f"{key} = {_show(value)} must be {rule.describe()}")
    return number


def _flag(key: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise _Problem(
            f"{key} = {_show(value)} must be a boolean (true or false), not {_type_name(value)}"
        )
    return value


def _choice(key: str, value: object, choices: tuple[str, ...], what: str) -> str:
    if not isinstance(value, str):
        raise _Problem(f"{key} = {_show(value)} must be a string, not {_type_name(value)}")
    if value not in choices:
        close = difflib.get_close_matches(value, choices, n=1)
        hint = f"did you mean {close[0]}?" if close else f"one of: {', '.join(choices)}"
        raise _Problem(f"{key} = {_show(value)} is not {what} ({hint})")
    return value


def _has_default(f: dataclasses.Field[Any]) -> bool:
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


def _table(name: str, cls: type[Any], raw: object) -> Any:
    if not isinstance(raw, dict):
        raise _Problem(f"{name} must be a table [{name}], not {_type_name(raw)}")
    fields = dataclasses.fields(cls)
    hints = typing.get_type_hints(cls)
    tables = [f.name for f in fields if dataclasses.is_dataclass(hints[f.name])]
    known = [f.name for f in fields if f.name not in tables]
    for key, value in raw.items():
        if key in known or key in tables:
            continue
        if isinstance(value, dict):
            raise _Problem(f"unknown table [{name}.{key}]")
        if not known and tables:
            only = ", ".join(f"[{name}.{t}]" for t in tables)
            raise _Problem(f"unknown key {name}.{key} ([{name}] holds only the table {only})")
        raise _unknown(name, key, known)
    values: dict[str, Any] = {}
    for f in fields:
        key, hint = f"{name}.{f.name}", hints[f.name]
        if f.name not in raw:
            if not _has_default(f):
                raise _Problem(f"missing key {key}")
        elif f.name in tables:
            values[f.name] = _table(key, hint, raw[f.name])
        elif hint is bool:
            values[f.name] = _flag(key, raw[f.name])
        elif hint is str:
            values[f.name] = _choice(key, raw[f.name], f.metadata["choices"], f.metadata["what"])
        else:
            values[f.name] = _number(key, raw[f.name], hint, f.metadata["rule"])
    return cls(**values)


def _name(data: dict[str, Any]) -> str:
    if "name" not in data:
        raise _Problem("missing key name")
    name = data["name"]
    if not isinstance(name, str):
        raise _Problem(f"name = {_show(name)} must be a string, not {_type_name(name)}")
    if not name.strip() or "\n" in name:
        raise _Problem(f"name = {_show(name)} must be a non-empty single line")
    return name


def _check_consistent(robot: Robot) -> None:
    """The rules that relate keys: what no single key's range can say."""
    body, base, battery = robot.body, robot.base, robot.battery
    if body.com_height_m > body.height_m:
        raise _Problem(
            f"body.com_height_m = {body.com_height_m:g} is above body.height_m = "
            f"{body.height_m:g}: the centre of mass must lie in the body"
        )
    if body.imu_height_m > body.height_m:
        raise _Problem(
            f"body.imu_height_m = {body.imu_height_m:g} is above body.height_m = "
            f"{body.height_m:g}: the IMU sits on the body"
        )
    rim_limit = base.mass_kg * base.wheel_radius_m**2
    if base.wheel_inertia_kg_m2 > rim_limit:
        raise _Problem(
            f"base.wheel_inertia_kg_m2 = {base.wheel_inertia_kg_m2:g} exceeds base.mass_kg x "
            f"base.wheel_radius_m^2 = {rim_limit:.3g}: more than all of the base's mass on the rim"
        )
    if battery.voltage_v <= robot.driver.drop_v:
        raise _Problem(
            f"battery.voltage_v = {battery.voltage_v:g} is not above driver.drop_v = "
            f"{robot.driver.drop_v:g}: the motors would get no voltage"
        )
    if 0.0 < battery.divider_ratio < 1.0:
        raise _Problem(
            f"battery.divider_ratio = {battery.divider_ratio:g} must be 0 (none wired) or >= 1 "
            "(a resistor divider only divides)"
        )
    if battery.divider_ratio > 0.0 and battery.voltage_v / battery.divider_ratio > _ADC_REFERENCE_V:
        raise _Problem(
            f"battery.divider_ratio = {battery.divider_ratio:g} puts "
            f"{battery.voltage_v / battery.divider_ratio:.3g} V of battery.voltage_v = "
            f"{battery.voltage_v:g} on ADC1, above its {_ADC_REFERENCE_V:g} V reference"
        )


def _check_holds(robot: Robot) -> None:
    check = hold_check(robot)
    if check.holds:
        return
    cutoff = robot.control.tilt_cutoff_deg
    raise _Problem(
        f"control.tilt_cutoff_deg = {cutoff:g}: the motors cannot hold this robot: catching a "
        f"{cutoff:g} deg lean needs |u| = {check.catch_force_n:.3g} N, but both motors stall at "
        f"{check.stall_force_n:.3g} N "
        f"({check.stall_current_a:.3g} A each at battery.voltage_v = "
        f"{robot.battery.voltage_v:g} V)"
    )


def parse_robot(text: str, *, path: Path) -> Robot:
    """Validate a robot file's text.

    Parameters
    ----------
    text : str
        The TOML text.
    path : pathlib.Path
        Where it came from: named in errors and kept in ``Robot.path``.

    Returns
    -------
    Robot

    Raises
    ------
    RobotFileError
        With one line naming the file, the key and the problem.

    """
    try:
        return _parse(text, path)
    except _Problem as exc:
        raise RobotFileError(f"robot file {path}: {exc}") from None


def _parse(text: str, path: Path) -> Robot:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _Problem(f"not valid TOML: {exc}") from None
    known = ["name", *_TABLES, *_OPTIONAL_TABLES]
    for key, value in data.items():
        if key not in known:
            if isinstance(value, dict):
                raise _Problem(f"unknown table [{key}] (tables: {', '.join(known[1:])})")
            raise _unknown(None, key, known)
    name = _name(data)
    tables: dict[str, Any] = {}
    for table, cls in _TABLES.items():
        if table not in data:
            raise _Problem(f"missing table [{table}]")
        tables[table] = _table(table, cls, data[table])
    for table, cls in _OPTIONAL_TABLES.items():
        tables[table] = _table(table, cls, data.get(table, {}))
    robot = Robot(name=name, toml_text=text, path=path, **tables)
    _check_consistent(robot)
    _check_holds(robot)
    return robot


def load_robot(path: Path | str | None = None) -> Robot:
    """Read and validate a robot file.

    Parameters
    ----------
    path : pathlib.Path or str, optional
        The file; by default :data:`DEFAULT_ROBOT_FILE` (the paper's robot).

    Returns
    -------
    Robot
        With ``path`` made absolute and ``toml_text`` the file's text.

    Raises
    ------
    RobotFileError
        One line naming the file, the key and the problem: an unreadable
        file, a TOML syntax error (with its line), a missing or unknown key
        or table, a wrong type, a non-finite or non-physical value, keys that
        contradict each other, or motors that cannot hold the robot.

    Examples
    --------
    >>> robot = load_robot()
    >>> robot.name, robot.body.mass_kg, robot.motor.gear_ratio
    ('paper', 0.285, 34.0)

    """
    file = DEFAULT_ROBOT_FILE if path is None else Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise RobotFileError(f"robot file {file}: cannot read it ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise RobotFileError(f"robot file {file}: not UTF-8 text ({exc.reason})") from None
    return parse_robot(text, path=file.resolve())


def robot_as_dict(robot: Robot) -> dict[str, Any]:
    """The robot's tables as the nested dict its TOML parses to, the optional keys' defaults in."""
    out: dict[str, Any] = {"name": robot.name}
    for table in (*_TABLES, *_OPTIONAL_TABLES):
        out[table] = dataclasses.asdict(getattr(robot, table))
    return out
