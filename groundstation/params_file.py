"""Parameter files: a robot's whole PARAMS set as TOML, read back, and compared.

The file is one ``[params]`` table with every field of ``protocol.spec.PARAM_FIELDS``
in wire order, each with its unit and meaning in a comment, so that a person
can read and edit it. The field list, bounds and integer fields are the
wire spec's (its one owner): a file names only fields the spec has, with
numbers inside their bounds. A file may name fewer fields: loading it changes
those, over the set the robot runs.

Examples
--------
>>> text = params_to_toml(Params.defaults(), source="defaults")  # doctest: +SKIP
>>> params_from_toml(text, base=Params.defaults()) == Params.defaults()  # doctest: +SKIP
True

"""

from __future__ import annotations

import math
import struct
import tomllib
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Final

import msgspec

from groundstation.errors import GroundstationError
from groundstation.record._schemas import f32_shortest
from protocol.messages import Params, params_hash
from protocol.spec import PARAM_FIELDS

__all__ = [
    "FieldDifference",
    "ParamsFileError",
    "differences",
    "params_from_toml",
    "params_to_toml",
    "read_params_file",
    "write_params_file",
]

TABLE: Final = "params"
_FIELDS: Final = {f.name: f for f in PARAM_FIELDS}


class ParamsFileError(GroundstationError, ValueError):
    """A parameter file that cannot be read, or names a field or value the robot cannot take."""


def _value_text(value: float, wire_type: str) -> str:
    # A float's repr always reads back as a TOML float ("30.0", "1e-06").
    return repr(f32_shortest(value)) if wire_type == "f32" else str(int(value))


def params_to_toml(params: Params, *, source: str) -> str:
    """The TOML text of a whole set (``source``: where it came from, for the header).

    Values are the f32 values the robot holds, written shortest (``29.6942``):
    reading them back gives the same set and the same hash.
    """
    stamp = datetime.now(UTC).isoformat(timespec="seconds")
    lines = [
        f"# groundstation parameter file: {source}, {stamp}",
        f"# parameter hash 0x{params_hash(params):08x} (FNV-1a of the PARAMS block)",
        "# `groundstation params load FILE` applies it; fields left out keep the robot's value.",
        "",
        f"[{TABLE}]",
    ]
    for field in PARAM_FIELDS:
        shown = _value_text(getattr(params, field.name), field.wire_type)
        lines.append(
            f"{field.name} = {shown}  # {field.unit}: {field.doc} [{field.min:g} .. {field.max:g}]"
        )
    return "\n".join(lines) + "\n"


def params_from_toml(text: str, *, base: Params, where: str = "the file") -> Params:
    """``base`` with the fields the TOML text names replaced.

    Raises
    ------
    ParamsFileError
        One line: not TOML, no ``[params]`` table, a field the wire spec does not
        have, a value that is not a number (or not whole for an integer field),
        not finite, or outside the field's bounds.

    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = f"{where} is not TOML: {exc}"
        raise ParamsFileError(msg) from None
    table = data.get(TABLE)
    if not isinstance(table, dict):
        msg = f"{where} has no [{TABLE}] table"
        raise ParamsFileError(msg)
    changes: dict[str, float | int] = {}
    for name, value in table.items():
        field = _FIELDS.get(name)
        if field is None:
            msg = (
                f"{where}: {name} is not a robot parameter (known: see `groundstation params save`)"
            )
            raise ParamsFileError(msg)
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f"{where}: {name} = {value!r} is not a number"
            raise ParamsFileError(msg)
        if not math.isfinite(value):
            msg = f"{where}: {name} = {value} is not finite"
            raise ParamsFileError(msg)
        if field.wire_type != "f32" and float(value) != int(value):
            msg = f"{where}: {name} = {value} must be a whole number"
            raise ParamsFileError(msg)
        if not field.min <= value <= field.max:
            msg = f"{where}: {name} = {value:g} is outside {field.min:g} .. {field.max:g}"
            raise ParamsFileError(msg)
        changes[name] = float(value) if field.wire_type == "f32" else int(value)
    # Through the wire's rounding: the set equals what the robot will echo.
    rounded = {k: _f32(v) if isinstance(v, float) else v for k, v in changes.items()}
    return msgspec.structs.replace(base, **rounded)


def _f32(value: float) -> float:
    rounded: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return rounded


def write_params_file(path: Path, params: Params, *, source: str, overwrite: bool = False) -> None:
    """Write ``params`` to ``path`` (refuses to replace a file unless ``overwrite``)."""
    if path.exists() and not overwrite:
        msg = f"{path} exists (add --overwrite to replace it)"
        raise ParamsFileError(msg)
    try:
        path.write_text(params_to_toml(params, source=source), encoding="utf-8")
    except OSError as exc:
        msg = f"cannot write {path}: {exc.strerror or exc}"
        raise ParamsFileError(msg) from None


def read_params_file(path: Path, *, base: Params) -> Params:
    """The set a parameter file describes, over ``base`` (see ``params_from_toml``)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        msg = f"cannot read {path}: {exc.strerror or exc}"
        raise ParamsFileError(msg) from None
    return params_from_toml(text, base=base, where=str(path))


@dataclass(frozen=True, slots=True)
class FieldDifference:
    """One field whose value differs between the compared sets (None: that set is unknown)."""

    name: str
    unit: str
    values: tuple[float | None, ...]


def differences(sets: dict[str, Params | None], *, rel: float = 1e-6) -> list[FieldDifference]:
    """The fields on which the given sets (by column name, in order) do not all agree.

    Values compare equal up to f32 rounding; an unknown set (None) is left out of
    the comparison but keeps its column.
    """
    out = []
    for field in PARAM_FIELDS:
        values = tuple(None if p is None else float(getattr(p, field.name)) for p in sets.values())
        known = [v for v in values if v is not None]
        if any(not math.isclose(v, known[0], rel_tol=rel, abs_tol=1e-9) for v in known):
            out.append(FieldDifference(field.name, field.unit, values))
    return out
