"""A session-shaped test robot for the UI's unit tests (not for the end-to-end tests).

It plays the robot's side of the protocol in-process: telemetry of a lightly
damped pendulum at a chosen rate, PARAM_ACK echoing what it got (with the
firmware's bounds check), COMMAND_ACK with the firmware's mode rules.
"""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import Future

from groundstation.listener import SimTruth
from groundstation.session_types import CommandResult, ParamResult
from protocol.codec import Received
from protocol.messages import (
    CommandAck,
    Hello,
    ParamAck,
    Params,
    Telemetry,
    check_nudge,
    check_params,
    position_hold,
)
from protocol.spec import Command, CommandStatus, Mode, ParamStatus


class FakeRobot:
    def __init__(self, rate_hz: float = 500.0) -> None:
        self.listeners: list[object] = []
        self.rate_hz = rate_hz
        self.params = Params.defaults()
        self.mode = Mode.READY
        self.phi_deg = 2.0
        self.phi_dot_dps = 0.0
        self.x_m = 0.0
        self.J = 0.0
        self.sent_params: list[Params] = []
        self.sent_commands: list[Command] = []
        self.sent_args: list[float] = []
        self.nudge_setpoint_m = 0.0  # accepted NUDGEs since ARM, as the firmware sums them
        self._rid = 0
        self._seq = 0
        self._t_us = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.ack_params = True
        self.force_status: ParamStatus | None = None
        self.param_futures: list[tuple[int, Params, Future[ParamResult]]] = []
        self.events: list[tuple[str, str, str, str]] = []

    def emit(self, level: str, source: str, code: str, text: str) -> None:
        """The session's station event (``Session.emit``)."""
        self.events.append((level, source, code, text))

    # -- StationLink (the Session's submit_* API) ----------------------------------
    def submit_params(self, params: Params) -> Future[ParamResult]:
        with self._lock:
            self._rid += 1
            rid = self._rid
            self.sent_params.append(params)
        future: Future[ParamResult] = Future()
        self.param_futures.append((rid, params, future))
        if self.ack_params:
            self.answer_params()
        return future

    def answer_params(self) -> None:
        """The robot answers every open PARAM_SET, as the firmware would."""
        while self.param_futures:
            rid, params, future = self.param_futures.pop(0)
            status, field = check_params(params)
            if self.force_status is not None:
                status, field = self.force_status, 0
            if status == ParamStatus.OK:
                self.params = params
            self._emit(ParamAck(rid, int(status), field, self.params, 0))
            outcome = "applied" if status == ParamStatus.OK else "rejected"
            future.set_result(
                ParamResult(
                    outcome,
                    params,
                    self.params,
                    ParamStatus(status),
                    None,
                    "ok" if outcome == "applied" else f"robot: {ParamStatus(status).name}",
                    rid,
                    0.004,
                    1,
                    False,
                )
            )

    def submit_command(self, command: Command, *, arg: float = 0.0) -> Future[CommandResult]:
        with self._lock:
            self._rid += 1
            rid = self._rid
            self.sent_commands.append(command)
            self.sent_args.append(arg)
        status = CommandStatus.OK
        if command == Command.ARM:
            if self.mode == Mode.READY:
                self.mode = Mode.ARMED
                self.J = 0.0
                self.nudge_setpoint_m = 0.0
            else:
                status = CommandStatus.REFUSED_MODE
        elif command == Command.NUDGE:
            held = self.mode == Mode.ARMED and position_hold(self.params)
            status = check_nudge(arg) if held else CommandStatus.REFUSED_MODE
            if status == CommandStatus.OK:
                self.nudge_setpoint_m += arg
        elif command == Command.DISARM:
            self.mode = Mode.DISARMED
        elif command == Command.CALIBRATE:
            self.mode = Mode.READY
        elif command == Command.RESET_J:
            self.J = 0.0
        self._emit(CommandAck(rid, int(command), int(status), int(self.mode)))
        future: Future[CommandResult] = Future()
        ok = status == CommandStatus.OK
        future.set_result(
            CommandResult(
                command,
                "ok" if ok else "refused",
                status,
                self.mode,
                "ok" if ok else status.name,
                rid,
                0.003,
                False,
            )
        )
        return future

    # -- SimControls ---------------------------------------------------------------
    def push(self, rate_rad_s: float) -> None:
        self.phi_dot_dps += math.degrees(rate_rad_s)

    def reset(self) -> None:
        self.phi_deg, self.phi_dot_dps, self.mode = 0.0, 0.0, Mode.DISARMED

    def set_tilt(self, tilt_deg: float) -> None:
        self.phi_deg, self.phi_dot_dps = tilt_deg, 0.0

    # -- running -------------------------------------------------------------------
    def _emit(self, message: object, truth: SimTruth | None = None) -> None:
        t_ns = time.time_ns()
        self._seq = (self._seq + 1) & 0xFFFF
        rec = Received(self._seq, message)  # type: ignore[arg-type]
        for listener in list(self.listeners):
            listener.on_received(t_ns, rec)  # type: ignore[attr-defined]
            if truth is not None:
                listener.on_truth(t_ns, truth)  # type: ignore[attr-defined]

    def step(self, n: int = 1) -> None:
        dt = 1.0 / self.rate_hz
        for _ in range(n):
            # A damped oscillation toward 0 when armed, a slow fall otherwise.
            k = 60.0 if self.mode == Mode.ARMED else -5.0
            acc = -k * self.phi_deg - 8.0 * self.phi_dot_dps
            self.phi_dot_dps += acc * dt
            self.phi_deg += self.phi_dot_dps * dt
            self.phi_deg = max(-60.0, min(60.0, self.phi_deg))
            self.x_m += 0.02 * dt
            u = -(self.params.k_phi * math.radians(self.phi_deg)) / 10
            if self.mode == Mode.ARMED:
                self.J += (1650 * math.radians(self.phi_deg) ** 2 + 3 * u * u) * dt
            self._t_us = (self._t_us + int(dt * 1e6)) & 0xFFFFFFFF
            enc = int(self.x_m / (2 * math.pi * 0.0325) * 1496)
            tm = Telemetry(
                self._t_us,
                0,
                0,
                16384,
                0,
                0,
                0,
                self.phi_deg + 0.3 * math.sin(self._t_us * 1e-4),
                self.phi_dot_dps,
                self.phi_deg,
                0.01,
                enc,
                enc,
                u,
                self.J,
                int(self.mode),
                0,
                400,
                0,
                0,
            )
            truth = SimTruth(
                self._t_us * 1e-6, self.phi_deg, math.radians(self.phi_dot_dps), self.x_m, 0.02
            )
            self._emit(tm, truth)

    def hello(self) -> None:
        self._emit(Hello(1, 0, 1, 0, 0, 0, 500, self._t_us // 1000, 0, 0, int(self.mode), 0))

    def start(self) -> None:
        def run() -> None:
            next_t = time.monotonic()
            i = 0
            while not self._stop.is_set():
                self.step(10)
                i += 1
                if i % 50 == 0:
                    self.hello()
                next_t += 10 / self.rate_hz
                self._stop.wait(max(0.0, next_t - time.monotonic()))

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2)
