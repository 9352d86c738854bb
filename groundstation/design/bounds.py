"""The firmware's parameter bounds, read from the protocol's one definition.

The design checks gains, weights and filter tunings against the bounds the
firmware enforces on a PARAM_SET, so that a design the station calls valid is
never rejected by the robot with OUT_OF_BOUNDS.
"""

from __future__ import annotations

import math

from groundstation.errors import DesignError
from protocol.spec import PARAM_FIELDS

__all__ = ["check_in_bounds", "param_bounds"]

_BOUNDS: dict[str, tuple[float, float]] = {p.name: (p.min, p.max) for p in PARAM_FIELDS}


def param_bounds(name: str) -> tuple[float, float]:
    """Inclusive ``(min, max)`` of the PARAMS field ``name``.

    Parameters
    ----------
    name : str
        A field of :data:`protocol.spec.PARAM_FIELDS` (``"k_phi"``, ``"kf_r"``, ...).

    Returns
    -------
    tuple of float

    Raises
    ------
    KeyError
        If there is no such field (a programming error, not a user error).

    """
    return _BOUNDS[name]


def check_in_bounds(name: str, value: float, *, what: str = "") -> str:
    """Raise unless ``value`` is finite and inside the bounds of field ``name``.

    Parameters
    ----------
    name : str
        PARAMS field name.
    value : float
        Value to check.
    what : str, optional
        Words put in front of the field name in the error (e.g. ``"gain"``).

    Returns
    -------
    str
        A one-line description of the passed check.

    Raises
    ------
    DesignError
        If ``value`` is not finite or outside ``[min, max]``.

    """
    lo, hi = param_bounds(name)
    label = f"{what} {name}".strip()
    if not math.isfinite(value):
        raise DesignError(f"{label} = {value} is not finite")
    if not lo <= value <= hi:
        raise DesignError(
            f"{label} = {value:.6g} is outside the firmware's bounds [{lo:g}, {hi:g}]"
        )
    return f"{label} = {value:.6g} in [{lo:g}, {hi:g}]"
