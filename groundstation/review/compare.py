"""Two recordings on a common time base (e.g. two gain sets released the same way).

A run is best compared from its release: ``CompareAlignment.from_files``
puts the second file's first arming on top of the first's (``align="release"``),
or the two starts on top of each other (``align="start"``). A time ``t_s`` of
the first file is ``t_s - offset_s`` in the second one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from groundstation.errors import RecordError
from groundstation.review.timeline import FloatArray, ReviewFile, Window

__all__ = ["Align", "CompareAlignment", "aligned_window", "first_release_s", "resample"]

Align = Literal["release", "start"]


def first_release_s(review: ReviewFile) -> float | None:
    """``t_s`` of the first arming (from the overview), None if the robot never armed."""
    overview = review.overview
    if overview is None or not overview.summary.releases:
        return None
    return overview.summary.releases[0].t_s + review.overview_offset_s()


@dataclass(frozen=True, slots=True)
class CompareAlignment:
    """How the second file's time maps onto the first's.

    Attributes
    ----------
    offset_s : float
        ``t_first = t_second + offset_s``.
    align : Align
        What was put on top of each other.
    note : str
        Why ``release`` fell back to ``start`` (a file that never armed), else empty.

    """

    offset_s: float
    align: Align
    note: str = ""

    @classmethod
    def from_files(
        cls, first: ReviewFile, second: ReviewFile, align: Align = "release"
    ) -> CompareAlignment:
        """Align ``second`` on ``first`` by their first release, or by their starts."""
        if align not in ("release", "start"):
            msg = f"unknown alignment {align!r}: use release or start"
            raise RecordError(msg)
        if align == "start":
            return cls(0.0, "start")
        a = first_release_s(first)
        b = first_release_s(second)
        if a is None or b is None:
            which = first.path if a is None else second.path
            return cls(0.0, "start", f"{which} never armed: aligned by the starts")
        return cls(a - b, "release")


def aligned_window(
    second: ReviewFile, alignment: CompareAlignment, start_s: float, end_s: float
) -> Window:
    """The second file's frames for the first file's range ``[start_s, end_s)``.

    Returns
    -------
    Window
        With station times on the first file's time base.

    """
    off = alignment.offset_s
    return second.window(start_s - off, end_s - off).shifted(off)


def resample(window: Window, column: str, t_s: FloatArray) -> FloatArray:
    """``column`` of ``window`` at the times ``t_s`` (linear; NaN outside the window)."""
    if window.size < 2:
        return np.full(t_s.shape, np.nan)
    y = window.col(column)
    out: FloatArray = np.interp(t_s, window.t_s, y, left=np.nan, right=np.nan)
    return out
