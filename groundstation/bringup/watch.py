"""A session listener that keeps the telemetry a bring-up step asks for, with its robot time.

A step opens a window (``start``), lets the user or the hand act, and takes
what arrived (``take``); nothing is kept between windows, so a long bring-up
does not grow. Times are robot seconds since the window's first frame (a
window is seconds long, so the u32 microsecond clock's wrap is one modulo).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from groundstation.errors import BringupError
from protocol.codec import Received
from protocol.messages import Telemetry

__all__ = ["Sample", "TelemetryWatch"]

_T_US_MOD = 1 << 32


@dataclass(frozen=True, slots=True)
class Sample:
    """One TELEMETRY frame and its robot time (s since the window's first frame)."""

    t_s: float
    telemetry: Telemetry


class TelemetryWatch:
    """Collect TELEMETRY between ``start`` and ``take``; add it to a session as a listener."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._window_us: int | None = None
        self._open = False
        self._samples: list[Sample] = []
        self._latest: Sample | None = None
        self._arrived = threading.Condition(self._lock)

    # SessionListener ---------------------------------------------------------------

    def on_received(self, t_ns: int, received: Received) -> None:
        """Keep a TELEMETRY frame (the newest always, the window's while one is open)."""
        message = received.message
        if not isinstance(message, Telemetry):
            return
        with self._lock:
            if self._window_us is None:
                self._window_us = message.t_us
            sample = Sample(((message.t_us - self._window_us) % _T_US_MOD) * 1e-6, message)
            self._latest = sample
            if self._open:
                self._samples.append(sample)
            self._arrived.notify_all()

    def on_event(self, t_ns: int, event: object) -> None:
        """Not used."""

    def on_link_stats(self, t_ns: int, stats: object) -> None:
        """Not used."""

    def on_truth(self, t_ns: int, truth: object) -> None:
        """Not used."""

    # steps ---------------------------------------------------------------------------

    def start(self) -> None:
        """Begin a window: samples from now on are kept."""
        with self._lock:
            self._samples = []
            self._open = True
            self._window_us = None
            self._latest = None

    def take(self) -> list[Sample]:
        """End the window and return its samples (oldest first)."""
        with self._lock:
            samples, self._samples, self._open = self._samples, [], False
        return samples

    def collect(
        self, seconds: float, *, fresh: bool = True, timeout_s: float | None = None
    ) -> list[Sample]:
        """Keep ``seconds`` more of robot time and return the window.

        With ``fresh`` (the default) a new window starts now; without it the open window
        (from ``start``) goes on, so what happened meanwhile (a turn while the user was
        asked to make it) is in it too.

        Raises
        ------
        BringupError
            Telemetry stopped before that much robot time arrived.

        """
        if fresh or not self._open:
            self.start()
        self.wait_latest(timeout_s=5.0)
        limit = timeout_s if timeout_s is not None else 10.0 * seconds + 10.0
        deadline = time.monotonic() + limit
        with self._lock:
            latest = self._latest
            until = (latest.t_s if latest is not None else 0.0) + seconds
            while True:
                latest = self._latest
                if latest is not None and latest.t_s >= until:
                    break
                left = deadline - time.monotonic()
                if left <= 0.0:
                    self._open = False
                    raise BringupError(
                        f"telemetry stopped: {seconds:g} s of robot time did not arrive in "
                        f"{limit:.0f} s"
                    )
                self._arrived.wait(min(left, 0.5))
        return self.take()

    def wait_latest(self, *, timeout_s: float) -> Sample:
        """The newest sample, waiting up to ``timeout_s`` for the first one.

        Raises
        ------
        BringupError
            No telemetry arrived in time.

        """
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while self._latest is None:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    raise BringupError(f"no telemetry from the robot in {timeout_s:g} s")
                self._arrived.wait(left)
            return self._latest
