"""Shared pieces of the proof tests: a listener that keeps everything, waiting, MCAP read-back."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from groundstation.record import open_recording
from protocol.messages import Hello, ParamAck, Telemetry
from tests.keeper import KeepingListener

ROOT = Path(__file__).resolve().parents[2]
PYTHON = ROOT / ".venv" / "bin" / "python"


class Keeper(KeepingListener):
    """A SessionListener that keeps every call, with views by message type."""

    wait_timeout_s = 5.0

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
