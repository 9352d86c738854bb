"""Events to jump to on the timeline: parameter changes, faults, pushes, arm and disarm.

All of them come from the overview (the ``/log`` entries and the applied
``/params`` sets the recorder kept in memory), so listing them costs nothing
on a big file. ``/log`` names are ``source.code`` (``robot.mode_change``,
``sim.push``, ``robot.fault``, ...): the recorder writes robot events and
station events with the same convention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

from groundstation.record import Overview

__all__ = ["EventKind", "TimelineEvent", "classify", "timeline_events"]

EventKind = Literal["arm", "disarm", "fault", "push", "params", "warning"]

_LEVEL_WARNING: Final = 3
_SAME_S: Final = 0.1
"""The robot's event and the station's echo of it arrive within this (s)."""


@dataclass(frozen=True, slots=True)
class TimelineEvent:
    """One entry of the jump list.

    Attributes
    ----------
    t_s : float
        Seconds since the recording's start (``ReviewFile`` time).
    kind : EventKind
        What happened.
    label : str
        One line for the list.

    """

    t_s: float
    kind: EventKind
    label: str


def classify(name: str, message: str, level: int) -> EventKind | None:  # noqa: PLR0911  (one return per kind reads as a table)
    """The kind of a ``/log`` entry, or None when it is not worth a jump.

    Parameters
    ----------
    name : str
        The entry's ``name`` (``source.code``).
    message : str
        Its text.
    level : int
        ``foxglove.Log`` level (1 debug .. 4 error).

    """
    code = name.rsplit(".", 1)[-1]
    text = message.lower()
    if code == "push":
        return "push"
    # ("eeprom_defaults" contains "fault" too: match the word, not the letters.)
    if (
        code == "fault"
        or code.startswith("fault_")
        or (code.startswith("mode") and "fault" in text)
    ):
        return "fault"
    if code.startswith("mode") or code == "command_ack":
        if code == "command_ack" and ": ok" not in text:
            return "warning" if level >= _LEVEL_WARNING else None
        if "disarm" in text:
            return "disarm"
        if "armed" in text or "command arm" in text:
            return "arm"
        return None  # calibrating, ready: not worth a jump
    if "params_rejected" in code or "param_ack" in code:
        return "warning"
    if level >= _LEVEL_WARNING:
        return "warning"
    return None


def timeline_events(overview: Overview | None, offset_s: float = 0.0) -> list[TimelineEvent]:
    """The jump list of a recording, in time order.

    Parameters
    ----------
    overview : Overview or None
        The recording's overview (``ReviewFile.overview``).
    offset_s : float
        ``t_s`` of the overview's zero (``ReviewFile.overview_offset_s()``).

    Returns
    -------
    list of TimelineEvent
        Arm/disarm once per change (the command ack, the robot's event and
        the station's mode event are one), faults and warnings (repeats of the
        same kind within ``_SAME_S`` dropped), every push, and every applied
        parameter set whose hash differs from the one before.

    """
    if overview is None:
        return []
    out: list[TimelineEvent] = []
    last_mode: str | None = None
    last_at: dict[str, float] = {}
    for e in overview.events:
        kind = classify(e.name, e.message, e.level)
        if kind is None:
            continue
        if kind in ("arm", "disarm"):
            # A disarm before any arm is the robot's boot state, not an event.
            if kind == last_mode or (kind == "disarm" and last_mode is None):
                last_mode = last_mode or kind
                continue
            last_mode = kind
        elif kind in ("fault", "warning"):
            if kind == "fault":
                last_mode = "fault"
            if e.t_s - last_at.get(kind, -math.inf) < _SAME_S:
                continue
        last_at[kind] = e.t_s
        out.append(TimelineEvent(e.t_s + offset_s, kind, f"{kind}: {e.message}"))
    previous: int | None = None
    for p in overview.params:
        if p.hash == previous:
            continue
        previous = p.hash
        label = f"params: K=({p.k1:.4f}, {p.k2:.4f}) Q11={p.q11:g} Q22={p.q22:g} R={p.r:g}"
        out.append(TimelineEvent(p.t_s + offset_s, "params", label))
    out.sort(key=lambda ev: ev.t_s)
    return out
