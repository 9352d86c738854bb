"""The page's hand: it shows the instruction, waits for Done, and stops on a timeout or Cancel."""

from __future__ import annotations

import threading
import time

import pytest

from groundstation.errors import BringupError
from groundstation.ui.setup_hand import PageHand, StepCancelled


class Page:
    """What the hand showed, in order (``None``: the instruction was hidden)."""

    def __init__(self) -> None:
        self.shown: list[str | None] = []
        self.asked = threading.Event()

    def show(self, text: str | None) -> None:
        self.shown.append(text)
        if text is not None:
            self.asked.set()


def press_later(page: Page, action: object) -> threading.Thread:
    def press() -> None:
        assert page.asked.wait(5.0)
        action()  # type: ignore[operator]

    thread = threading.Thread(target=press)
    thread.start()
    return thread


def test_done_ends_the_wait_and_hides_the_instruction() -> None:
    page = Page()
    hand = PageHand(page.show, timeout_s=10.0)
    presser = press_later(page, hand.done)
    start = time.monotonic()
    hand.tilt_forward(15.0)
    presser.join()
    assert time.monotonic() - start < 5.0
    assert page.shown == [
        "Tilt the robot about 15 deg forward (the way it drives) and hold it, then press Done.",
        None,
    ]


def test_nobody_pressing_done_stops_the_step_after_the_timeout() -> None:
    page = Page()
    hand = PageHand(page.show, timeout_s=0.3)
    start = time.monotonic()
    with pytest.raises(StepCancelled, match=r"nobody pressed Done in 0.3 s"):
        hand.stand_upright()
    waited = time.monotonic() - start
    assert 0.3 <= waited < 2.0
    assert page.shown == ["Hold the robot upright and still, then press Done.", None]


def test_cancel_stops_the_wait_at_once_and_every_later_one() -> None:
    page = Page()
    hand = PageHand(page.show, timeout_s=60.0)
    presser = press_later(page, lambda: hand.cancel("the page that ran it closed"))
    start = time.monotonic()
    with pytest.raises(StepCancelled, match="the page that ran it closed"):
        hand.stand_upright()
    presser.join()
    assert time.monotonic() - start < 5.0
    assert hand.cancelled
    # the step's next move is refused without asking the page again
    with pytest.raises(StepCancelled):
        hand.tilt_forward(15.0)
    assert page.shown == ["Hold the robot upright and still, then press Done.", None]


def test_a_stopped_step_is_a_bringup_error_the_runner_shows_as_one_line() -> None:
    assert issubclass(StepCancelled, BringupError)
