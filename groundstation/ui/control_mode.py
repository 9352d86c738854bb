"""Which control law a parameter set runs: the paper's balance or position hold.

The firmware runs one law, ``u = -K [x, x_dot, phi, phi_dot]``; the paper's
2-state mode is that law with ``k_x = k_xdot = 0``. So the mode is not a
separate setting on the robot: it is read from the gains the robot echoed,
and the panel's switch only decides which design the next Apply sends.
Pure functions, no viser.
"""

from __future__ import annotations

from typing import Final, Literal

from groundstation.ui.rules import Refused
from protocol.messages import Params

ControlMode = Literal["paper", "position_hold"]

PAPER: Final = "paper"
POSITION_HOLD: Final = "position_hold"

#: The panel's switch, in its order (the dropdown's options).
MODE_LABELS: Final[dict[ControlMode, str]] = {
    "paper": "Paper (2-state)",
    "position_hold": "Position hold (4-state)",
}
#: Short names for the status line.
MODE_SHORT: Final[dict[ControlMode, str]] = {"paper": "2-state", "position_hold": "4-state"}

_BY_LABEL: Final[dict[str, ControlMode]] = {label: mode for mode, label in MODE_LABELS.items()}


def mode_of(params: Params) -> ControlMode:
    """The law ``params`` makes the robot run: position hold when K_x or K_xdot is nonzero."""
    return POSITION_HOLD if params.k_x != 0.0 or params.k_xdot != 0.0 else PAPER


def mode_from_label(value: object) -> ControlMode:
    """The mode a switch value names, or :class:`Refused` (a raw client can send anything)."""
    if isinstance(value, str) and value in _BY_LABEL:
        return _BY_LABEL[value]
    options = ", ".join(repr(label) for label in MODE_LABELS.values())
    msg = f"Control mode: {value!r} is not one of {options}"
    raise Refused(msg)


def fallback_text(dead_wheels: int) -> str:
    """The firmware's encoder fallback (EVENT ENCODER_FALLBACK arg: 1 left, 2 right, 3 both)."""
    wheels = {1: "left encoder", 2: "right encoder"}.get(dead_wheels, "both encoders")
    return f"encoder fallback: 2-state law ({wheels} dead) until disarmed"


def describe(params: Params | None, encoder_fallback: int = 0) -> str:
    """One line for the panel: the mode the robot runs and its gains.

    ``encoder_fallback``: the dead wheels of an ENCODER_FALLBACK since the last
    ARM (0: none); the firmware then runs the 2-state law whatever the gains say.
    """
    if params is None:
        return "unknown (no parameters from the robot yet)"
    mode = mode_of(params)
    gains = f"K_phi = {params.k_phi:.4f}, K_phidot = {params.k_phidot:.4f}"
    if mode == POSITION_HOLD:
        gains = f"K_x = {params.k_x:.4f}, K_xdot = {params.k_xdot:.4f}, " + gains
        if encoder_fallback:
            return f"**Paper (2-state), {fallback_text(encoder_fallback)}**; applied: {gains}"
    return f"**{MODE_LABELS[mode]}**: {gains}"
