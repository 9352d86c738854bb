"""Server-side rules for every value and command that comes from a browser.

Viser's ``min``/``max``/``disabled`` only change how a widget looks: a client
can send any number for any widget it has (VISER-NOTES.md). So every value is
checked here, on the server, before it can change anything: finite, inside
the range the widget shows, inside the protocol's bounds. Pure functions, no
viser, so the rules are unit-tested without a browser.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Final

import numpy as np

from protocol.messages import Params, position_hold
from protocol.spec import NUDGE_MAX_M, PARAM_FIELDS, Command, Mode

_BOUNDS: Final = {p.name: (float(p.min), float(p.max)) for p in PARAM_FIELDS}


class Refused(ValueError):
    """A value or command the station does not pass on; ``str()`` is the visible reason."""


def number(label: str, value: object) -> float:
    """``value`` as a finite float, or :class:`Refused` with a one-line reason.

    The one coercion of every value a browser sends: only real numbers pass
    (int, float, numpy's), never ``bool`` (``True`` would become 1) nor ``str``
    (``"7.25"`` would become 7.25): a value of the wrong type is a client's
    mistake or forgery, not a number to guess at.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        shown = repr(value)
        if len(shown) > 40:
            shown = shown[:37] + "..."
        msg = f"{label}: {shown} is not a number"
        raise Refused(msg)
    try:
        v = float(value)
    except (OverflowError, ValueError):  # an int beyond float's range
        v = math.inf
    if not math.isfinite(v):
        msg = f"{label}: {v} is not finite"
        raise Refused(msg)
    return v


def direction(label: str, value: object) -> int:
    """``value`` as +1 or -1 (an int, not ``True``), or :class:`Refused`."""
    if isinstance(value, bool) or not isinstance(value, int) or value not in (1, -1):
        msg = f"{label}: direction {value!r} is not +1 or -1"
        raise Refused(msg)
    return int(value)


def switch(label: str, value: object) -> bool:
    """``value`` as an on/off switch: only ``True`` or ``False``, or :class:`Refused`."""
    if not isinstance(value, bool):
        msg = f"{label}: {value!r} is not on or off"
        raise Refused(msg)
    return value


@dataclass(frozen=True, slots=True)
class Range:
    """The range a widget shows, enforced on the server too.

    ``param`` names the protocol field whose bounds also apply (the tighter wins).
    """

    label: str
    lo: float
    hi: float
    step: float
    param: str | None = None

    def check(self, value: object) -> float:
        """``value`` as a float, or :class:`Refused` with a one-line reason."""
        v = number(self.label, value)
        lo, hi = self.lo, self.hi
        if self.param is not None:
            p_lo, p_hi = _BOUNDS[self.param]
            lo, hi = max(lo, p_lo), min(hi, p_hi)
        if not lo <= v <= hi:
            msg = f"{self.label} = {v:g} is outside {lo:g}..{hi:g}"
            raise Refused(msg)
        return v

    def clamp(self, value: float) -> float:
        """The nearest value inside the range (for display of out-of-range state)."""
        return min(self.hi, max(self.lo, value))


# The tuning widgets' ranges: around the paper's designs, within the protocol bounds.
Q11 = Range("Q11", 0.0, 10000.0, 10.0, "q_phi")
Q22 = Range("Q22", 0.0, 500.0, 1.0, "q_phidot")
R = Range("R", 0.01, 100.0, 0.01, "r")
K1 = Range("K1", 0.0, 500.0, 0.01, "k_phi")
K2 = Range("K2", 0.0, 100.0, 0.01, "k_phidot")
# Position hold (4-state): the weights span the gentle default (0.1, 0) to past the
# stiff preset (10000, 1000); the gains are negative in the LQR design (the robot
# leans back toward its start), so their widget ranges are the protocol's.
Q_X = Range("Q_x", 0.0, 20000.0, 0.1, "q_x")
Q_XDOT = Range("Q_xdot", 0.0, 2000.0, 0.1, "q_xdot")
K_X = Range("K_x", -500.0, 500.0, 0.01, "k_x")
K_XDOT = Range("K_xdot", -500.0, 500.0, 0.01, "k_xdot")
KF_Q_ANGLE = Range("Q_angle", 1e-6, 10.0, 1e-4, "kf_q_angle")
KF_Q_BIAS = Range("Q_bias", 1e-6, 10.0, 1e-4, "kf_q_bias")
KF_R = Range("R_measure", 1e-4, 1000.0, 0.01, "kf_r")
PUSH_RAD_S = Range("Push", -5.0, 5.0, 0.1)
TILT_DEG = Range("Tilt", -30.0, 30.0, 0.5)
PREVIEW_S = Range("Preview window", 1.0, 30.0, 1.0)
# One NUDGE moves the position-hold setpoint at most NUDGE_MAX_M (the robot's bound too).
NUDGE_CM = Range("Nudge (cm)", -100.0 * NUDGE_MAX_M, 100.0 * NUDGE_MAX_M, 0.5)


def check_command(command: Command, mode: int | None) -> None:
    """Refuse a command the robot's mode does not allow (the firmware checks again).

    Rules: nothing but DISARM in FAULT; ARM only from READY; CALIBRATE not while
    ARMED; every command needs a robot that has reported its mode.
    """
    if mode is None:
        msg = f"{command.name}: no telemetry from the robot yet"
        raise Refused(msg)
    if command == Command.DISARM:
        return
    if mode == Mode.FAULT:
        msg = f"{command.name} refused in FAULT: disarm first"
        raise Refused(msg)
    if command == Command.ARM and mode != Mode.READY:
        msg = f"ARM needs READY (robot is {_mode(mode)}); calibrate first"
        raise Refused(msg)
    if command == Command.CALIBRATE and mode in (Mode.ARMED, Mode.CALIBRATING):
        msg = f"CALIBRATE refused while {_mode(mode)}"
        raise Refused(msg)
    if command == Command.SAVE_PARAMS and mode == Mode.ARMED:
        msg = "SAVE to EEPROM refused while ARMED (EEPROM writes stall the loop)"
        raise Refused(msg)


def _mode(mode: int) -> str:
    try:
        return Mode(mode).name
    except ValueError:
        return f"mode {mode}"


def check_nudge(mode: int | None, applied: Params | None, encoder_fallback: int = 0) -> None:
    """Refuse a NUDGE the robot would refuse: it moves the setpoint of a running position hold.

    The robot runs position hold when ARMED with x gains or weights applied
    (``protocol.messages.position_hold``) and no ENCODER_FALLBACK since ARM; the
    station also refuses K_x = 0, where the robot would take the nudge and move nothing.
    """
    if mode is None:
        msg = "NUDGE: no telemetry from the robot yet"
        raise Refused(msg)
    if mode == Mode.FAULT:
        msg = "NUDGE refused in FAULT: disarm first"
        raise Refused(msg)
    why = ""
    if mode != Mode.ARMED:
        why = f"robot is {_mode(mode)}"
    elif applied is None:
        why = "the robot's parameters are not known yet"
    elif not position_hold(applied):
        why = "the robot runs the paper's 2-state law"
    elif encoder_fallback:
        why = "encoder fallback: the 2-state law until disarmed"
    elif applied.k_x == 0.0:
        # The robot would accept it (its x terms run) and move nothing: say so instead.
        why = "K_x = 0: a setpoint moves nothing"
    if why:
        msg = f"NUDGE needs position hold while ARMED ({why})"
        raise Refused(msg)
