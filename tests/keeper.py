"""A SessionListener for tests that keeps every call (shared by the link and proof tests)."""

from __future__ import annotations

import threading
import time

from groundstation.link.stats import LinkStats
from groundstation.listener import SimTruth, StationEvent
from protocol.codec import Received


class KeepingListener:
    """Keeps frames, events, link stats and truth; waits for event codes."""

    wait_timeout_s = 3.0

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.frames: list[tuple[int, Received]] = []
        self.events: list[tuple[int, StationEvent]] = []
        self.stats: list[LinkStats] = []
        self.truth: list[SimTruth] = []

    def on_received(self, t_ns: int, received: Received) -> None:
        with self.lock:
            self.frames.append((t_ns, received))

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        with self.lock:
            self.events.append((t_ns, event))

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        with self.lock:
            self.stats.append(stats)

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        with self.lock:
            self.truth.append(truth)

    def codes(self) -> list[str]:
        with self.lock:
            return [e.code for _, e in self.events]

    def wait_for(
        self, code: str, timeout_s: float | None = None, *, after: int = 0
    ) -> StationEvent:
        """The first event with ``code`` among events[after:], waiting up to ``timeout_s``."""
        timeout_s = self.wait_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                for _, event in self.events[after:]:
                    if event.code == code:
                        return event
            time.sleep(0.005)
        raise AssertionError(f"no {code!r} event within {timeout_s} s; got {self.codes()}")
