"""A minimal station for the simulated-robot tests: decode frames, send commands, keep truth.

Deliberately small (the real station is ``groundstation.link``): one thread
reads the pty through pyserial into a StreamDecoder, another list collects
the harness's truth records.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import serial

from groundstation.sim import SimulatedRobot, TruthSample
from protocol import messages as msg
from protocol.codec import Received, StreamDecoder, encode
from protocol.spec import Command


class Station:
    """Reads every frame from ``robot.port``; sends COMMAND / PARAM_SET frames."""

    def __init__(self, robot: SimulatedRobot, *, truth_hz: float = 500.0) -> None:
        self.robot = robot
        self.port = serial.Serial(robot.port, 1_000_000, timeout=0.02, write_timeout=5)
        self.decoder = StreamDecoder()
        self.received: list[Received] = []
        self.truth: list[TruthSample] = []
        self._seq = 0
        self._request = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        if truth_hz:
            self._truth_thread = threading.Thread(
                target=self._collect_truth, args=(truth_hz,), daemon=True
            )
            self._truth_thread.start()

    def _run(self) -> None:
        attached = False
        while not self._stop.is_set():
            try:
                chunk = self.port.read(65536)
            except (serial.SerialException, OSError, TypeError):
                return
            if not attached:
                # The pty may already carry the tail of a frame sent before we opened it: a
                # first piece that is not a whole good frame is dropped, as a receiver
                # attaching mid-stream must, so the counters count what the link did.
                end = chunk.find(0)
                if end < 0:
                    continue
                if not StreamDecoder().feed(chunk[: end + 1]):
                    chunk = chunk[end + 1 :]
                attached = True
            frames = self.decoder.feed(chunk)
            if frames:
                with self._lock:
                    self.received.extend(frames)

    def _collect_truth(self, rate_hz: float) -> None:
        for sample in self.robot.truth_samples(rate_hz):
            self.truth.append(sample)
            if self._stop.is_set():
                return

    def frames(self) -> list[Received]:
        """Every frame received so far, in order (a copy)."""
        with self._lock:
            return list(self.received)

    def messages(self, kind: type[Any]) -> list[Any]:
        with self._lock:
            return [r.message for r in self.received if isinstance(r.message, kind)]

    def telemetry(self) -> list[msg.Telemetry]:
        return self.messages(msg.Telemetry)

    def wait_for(self, what: Callable[[], Any], timeout_s: float = 30.0) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = what()
            if value:
                return value
            time.sleep(0.01)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

    def t_s(self) -> float:
        """Robot time of the newest TELEMETRY frame."""
        tel = self.telemetry()
        return tel[-1].t_us * 1e-6 if tel else 0.0

    def wait_t(self, t_s: float, timeout_s: float = 60.0) -> None:
        self.wait_for(lambda: self.t_s() >= t_s, timeout_s)

    def send(self, message: Any) -> None:
        self.port.write(encode(message, self._seq))
        self._seq = (self._seq + 1) & 0xFFFF

    def command(self, command: Command) -> msg.CommandAck:
        self._request += 1
        rid = self._request
        self.send(msg.CommandMsg(request_id=rid, command=int(command), arg=0.0))
        return self.wait_for(
            lambda: next((a for a in self.messages(msg.CommandAck) if a.request_id == rid), None),
            10.0,
        )

    def set_params(self, params: msg.Params) -> msg.ParamAck:
        self._request += 1
        rid = self._request
        self.send(msg.ParamSet(request_id=rid, params=params))
        return self.wait_for(
            lambda: next((a for a in self.messages(msg.ParamAck) if a.request_id == rid), None),
            10.0,
        )

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.port.close()
