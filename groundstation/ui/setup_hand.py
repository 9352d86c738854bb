"""The user's hands on a page: a bring-up step shows what to do and waits for Done.

``PageHand`` is bring-up's ``Hand`` for the live UI: each move the step needs
(stand the robot upright, tilt it forward) is shown as one instruction on the
page that started the step, and the step goes on when the user presses Done.
Nobody pressing Done in time, Cancel, or the page closing stops the step with
``StepCancelled``, so a worker never waits for a page that is gone.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Final

from groundstation.bringup.prompt import (
    LIFT_WHEELS,
    ROLL_FORWARD,
    STAND_UPRIGHT,
    tilt_forward_text,
)
from groundstation.errors import BringupError

__all__ = ["HAND_TIMEOUT_S", "PageHand", "StepCancelled"]

HAND_TIMEOUT_S: Final = 120.0
"""How long a step waits for Done: long enough to pick the robot up, short enough that a
forgotten page does not hold the station's bring-up."""


class StepCancelled(BringupError):
    """The step was stopped before its verdict (Cancel, no Done in time, the page closed)."""


class PageHand:
    """Show each instruction with ``show(text)`` and wait for ``done()``.

    Parameters
    ----------
    show : callable
        Called with the instruction when the step waits and with ``None`` when it stops
        waiting (the page hides the instruction and its buttons).
    timeout_s : float
        How long to wait for ``done()``.

    """

    def __init__(
        self, show: Callable[[str | None], object], *, timeout_s: float = HAND_TIMEOUT_S
    ) -> None:
        self._show = show
        self._timeout_s = timeout_s
        self._answered = threading.Event()
        self._cancelled = threading.Event()
        self._reason = ""

    def done(self) -> None:
        """The user did what the instruction says (the Done button)."""
        self._answered.set()

    def cancel(self, reason: str = "cancelled on the page") -> None:
        """Stop the step: the wait in progress (and any later one) raises ``StepCancelled``."""
        self._reason = reason
        self._cancelled.set()
        self._answered.set()

    @property
    def cancelled(self) -> bool:
        """``cancel`` was called."""
        return self._cancelled.is_set()

    def stand_upright(self) -> None:
        """Ask for the robot upright and still."""
        self._ask(STAND_UPRIGHT)

    def tilt_forward(self, tilt_deg: float) -> None:
        """Ask for the robot tilted forward by about ``tilt_deg`` and held there."""
        self._ask(tilt_forward_text(tilt_deg))

    def lift_wheels(self) -> None:
        """Ask for the robot lifted (or on a stand), both wheels free."""
        self._ask(LIFT_WHEELS)

    def guide_on_floor(self) -> bool:
        """A person's hand rolls the robot instead (safer than letting a motor drive it)."""
        return False

    def roll_forward(self) -> None:
        """Ask for the robot rolled forward on the floor by about one wheel turn."""
        self._ask(ROLL_FORWARD)

    def _ask(self, text: str) -> None:
        if self._cancelled.is_set():
            raise StepCancelled(self._reason)
        self._answered.clear()
        self._show(f"{text}, then press Done.")
        try:
            answered = self._answered.wait(self._timeout_s)
        finally:
            self._show(None)
        if self._cancelled.is_set():
            raise StepCancelled(self._reason)
        if not answered:
            raise StepCancelled(f"nobody pressed Done in {self._timeout_s:g} s: the step stopped")
