"""Write what bring-up found into the robot file's ``[wiring]`` table, keeping everything else.

The file is the user's: its comments, order and other tables stay as they
are. Only the ``[wiring]`` keys bring-up knows are replaced in place (or
added at the end of the table, or the table is appended when the file has
none). The new text is loaded by the robot file's own loader before anything
is written, and written by rename, so a failure leaves the old file whole.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Final

from groundstation.robot import Robot, Wiring, parse_robot

__all__ = ["WIRING_KEYS", "with_wiring", "write_wiring"]

WIRING_KEYS: Final = tuple(f.name for f in dataclasses.fields(Wiring))
"""The ``[wiring]`` keys (the robot file's ``Wiring``), in the order missing ones are added."""

_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-\s]+?)\s*\]\s*(#.*)?$")
_KEY = re.compile(r"^(\s*)([A-Za-z0-9_\-]+)(\s*=\s*)([^#]*?)(\s*#.*)?$")


def _value(value: str | bool) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def with_wiring(text: str, wiring: Mapping[str, str | bool]) -> str:
    """The robot file's text with ``wiring``'s keys set in its ``[wiring]`` table.

    Parameters
    ----------
    text : str
        The robot file.
    wiring : mapping
        Keys of ``WIRING_KEYS`` and their values (str for ``imu_mount``, bool else).

    Returns
    -------
    str
        The new text; lines outside the replaced values are unchanged.

    """
    unknown = set(wiring) - set(WIRING_KEYS)
    if unknown:
        raise ValueError(f"not a [wiring] key: {', '.join(sorted(unknown))}")
    lines = text.splitlines(keepends=True)
    start = end = None
    for i, line in enumerate(lines):
        header = _HEADER.match(line)
        if header is None:
            continue
        if start is not None:
            end = i
            break
        if header.group(1).replace(" ", "") == "wiring":
            start = i
    if start is None:
        block = "".join(f"{key} = {_value(wiring[key])}\n" for key in WIRING_KEYS if key in wiring)
        sep = "" if text.endswith("\n") or not text else "\n"
        return f"{text}{sep}\n[wiring]\n# Written by groundstation bringup.\n{block}"
    if end is None:
        end = len(lines)
    # the table's last key line: added keys go after it, before the comments that
    # introduce the next table
    last_key = start
    done: set[str] = set()
    for i in range(start + 1, end):
        key = _KEY.match(lines[i].rstrip("\n"))
        if key is None or lines[i].lstrip().startswith("#"):
            continue
        last_key = i
        name = key.group(2)
        if name in wiring:
            newline = "\n" if lines[i].endswith("\n") else ""
            indent, eq, comment = key.group(1), key.group(3), key.group(5) or ""
            lines[i] = f"{indent}{name}{eq}{_value(wiring[name])}{comment}{newline}"
            done.add(name)
    added = [
        f"{key} = {_value(wiring[key])}\n"
        for key in WIRING_KEYS
        if key in wiring and key not in done
    ]
    if added and not lines[last_key].endswith("\n"):
        lines[last_key] += "\n"
    lines[last_key + 1 : last_key + 1] = added
    return "".join(lines)


def write_wiring(path: Path, wiring: Mapping[str, str | bool]) -> Robot:
    """Set ``wiring`` in the robot file at ``path`` and return the robot it now describes.

    Raises
    ------
    RobotFileError
        The new text does not load (nothing is written).
    OSError
        The file cannot be written (the old one stays whole).

    """
    text = path.read_text(encoding="utf-8")
    new_text = with_wiring(text, wiring)
    robot = parse_robot(new_text, path=path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(new_text)
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return robot
