"""Shared pieces of the proof tests: a listener that keeps everything, waiting, MCAP read-back."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from groundstation.link.stats import LinkStats
from groundstation.listener import SimTruth, StationEvent
from groundstation.record import open_recording
from protocol.codec import Received
from protocol.messages import Hello, ParamAck, Telemetry

ROOT = Path(__file__).resolve().parents[2]
PYTHON = ROOT / ".venv" / "bin" / "python"


class Keeper:
    """A SessionListener that keeps every call."""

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

    def telemetry(self) -> list[tuple[int, Telemetry]]:
        with self.lock:
            return [(r.seq, r.message) for _, r in self.frames if isinstance(r.message, Telemetry)]

    def last_hello_uptime_ms(self) -> int:
        with self.lock:
            hellos = [r.message for _, r in self.frames if isinstance(r.message, Hello)]
        return hellos[-1].uptime_ms if hellos else -1

    def acks(self) -> list[ParamAck]:
        with self.lock:
            return [r.message for _, r in self.frames if isinstance(r.message, ParamAck)]

    def wait_for(self, code: str, timeout_s: float = 5.0, *, after: int = 0) -> StationEvent:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                for _, event in self.events[after:]:
                    if event.code == code:
                        return event
            time.sleep(0.005)
        raise AssertionError(f"no {code!r} event within {timeout_s} s; got {self.codes()}")


def wait_until(predicate: Callable[[], Any], timeout_s: float = 5.0, what: str = "") -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.005)
    raise AssertionError(f"not within {timeout_s} s: {what or predicate}")


def read_recording(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """Topic -> [(log_time_ns, message)] of a recording."""
    out: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    with open_recording(path) as rec:
        for m in rec.messages():
            out.setdefault(m.topic, []).append((m.log_time_ns, m.data or {}))
    return out


def seq_runs(seqs: list[int]) -> list[tuple[int, int]]:
    """Maximal runs of consecutive (mod 2^16) sequence numbers: [(first, length)]."""
    runs: list[tuple[int, int]] = []
    for s in seqs:
        if runs and (runs[-1][0] + runs[-1][1]) & 0xFFFF == s:
            runs[-1] = (runs[-1][0], runs[-1][1] + 1)
        else:
            runs.append((s, 1))
    return runs
