"""A hostile page in a process of its own: it floods one slider with valid values.

``python -m tests.proof.flood URL LABEL RATE_HZ SECONDS LO HI`` connects like a
page, prints ``ready`` once it holds the slider, waits for a line on stdin,
then sends values from LO to HI (cycling) at RATE_HZ for SECONDS and prints
how many it sent. In its own process it takes no CPU time from the station's
interpreter, as a client on another machine would not. :class:`Flood` starts
it from a test; :class:`DisarmWatch` times the robot's answer.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from protocol.messages import Telemetry
from protocol.spec import Mode
from tests.proof.wsclient import WsClient

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str]) -> int:
    url, label = argv[0], argv[1]
    rate_hz, seconds, lo, hi = (float(x) for x in argv[2:6])
    client = WsClient(url)
    try:
        deadline = time.monotonic() + 60.0
        uuid = None
        while uuid is None and time.monotonic() < deadline:
            uuid = client.uuid_of(label)
            time.sleep(0.05)
        if uuid is None:
            sys.stdout.write(f"no widget {label!r}\n")
            return 1
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        sys.stdin.readline()
        period_s = 1.0 / rate_hz
        steps = 300
        sent = 0
        start = next_s = time.monotonic()
        while time.monotonic() - start < seconds:
            client.send_update(uuid, lo + (hi - lo) * (sent % steps) / steps)
            sent += 1
            next_s += period_s
            time.sleep(max(0.0, next_s - time.monotonic()))
        sys.stdout.write(f"sent {sent} in {time.monotonic() - start:.2f} s\n")
        sys.stdout.flush()
    finally:
        client.close()
    return 0


class DisarmWatch:
    """A session listener: when the robot's telemetry first says it is no longer ARMED."""

    def __init__(self) -> None:
        self.armed_seen = False
        self.disarmed_s: float | None = None

    def on_received(self, t_ns: int, received: Any) -> None:
        m = received.message
        if not isinstance(m, Telemetry):
            return
        if m.mode == Mode.ARMED:
            self.armed_seen = True
        elif self.armed_seen and self.disarmed_s is None:
            self.disarmed_s = time.monotonic()

    def on_event(self, t_ns: int, event: Any) -> None:
        pass

    def on_link_stats(self, t_ns: int, stats: Any) -> None:
        pass

    def on_truth(self, t_ns: int, truth: Any) -> None:
        pass


class Flood:
    """``flood.py`` in its own process: a page sending valid values to a slider at ``rate_hz``."""

    def __init__(
        self, url: str, *, rate_hz: float = 500.0, seconds: float = 6.0, label: str = "Q11"
    ) -> None:
        self.label = label
        self.proc = subprocess.Popen(
            [str(ROOT / ".venv" / "bin" / "python"), "-m", "tests.proof.flood", url, self.label,
             str(rate_hz), str(seconds), "1000", "4000"],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line.strip() == "ready", line

    def start(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def result(self) -> float:
        """Values sent per second."""
        out, _ = self.proc.communicate(timeout=60)
        sent, seconds = out.split()[1], out.split()[3]
        return int(sent) / float(seconds)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
