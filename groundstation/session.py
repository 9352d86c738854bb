"""The session: the one hub between the robot's link and everything that shows or records it.

Data flows one way: the link's reader thread hands decoded frames and link
events to the session's inbox; the session's own thread updates the state
(latest telemetry, ring buffers, mode, parameters, commands), then calls every
registered :class:`~groundstation.listener.SessionListener` in order. The UI
and the recorder talk only to a ``Session``: ``snapshot()`` for state,
``window()`` for plots, ``set_params()`` / ``command()`` to act.

Safety, mirrored from the firmware (which stays the final judge):

- A parameter set leaves the station only when every value is finite and inside
  ``protocol.spec.PARAM_FIELDS`` bounds and the gains stabilise the nominal
  model (``groundstation.design.lqr.validate_gains``); otherwise ``DesignError``
  and nothing is sent. ``loop_hz`` does not change while ARMED.
- ARM only in READY and with the tilt inside the arm window; in FAULT, only DISARM.
- NUDGE only while ARMED with position hold running (applied ``k_x``/``k_xdot``/
  ``q_x``/``q_xdot`` not all 0, no ENCODER_FALLBACK since ARM), and with a finite
  shift within ``+-NUDGE_MAX_M``.
- After a robot reboot the robot runs its boot parameters: the station re-sends
  its desired set only with ``auto_reapply``, else an event asks the user.

Examples
--------
>>> with Session("/dev/ttyACM0") as session:  # doctest: +SKIP
...     session.start()
...     session.set_params(params).ok
...     session.arm()

"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from enum import IntEnum
from queue import Empty, SimpleQueue
from typing import TYPE_CHECKING

import msgspec

from groundstation.errors import DesignError, LinkError
from groundstation.link.handshake import describe_hello
from groundstation.link.items import (
    FramesReceived,
    LinkDown,
    LinkItem,
    LinkProblem,
    LinkUp,
    RobotRebooted,
)
from groundstation.link.link import Link, LinkConfig
from groundstation.link.stats import LinkStats
from groundstation.listener import EventLevel, SessionListener, SimTruth, StationEvent
from groundstation.session_params import (
    GainCache,
    InFlight,
    ParamsBook,
    check_params_station,
    field_name,
    to_wire,
)
from groundstation.session_ring import TelemetryRing, TelemetryWindow
from groundstation.session_types import (
    CommandResult,
    ParamResult,
    ParamsSnapshot,
    RecordingStatus,
    SessionOptions,
    SessionSnapshot,
)
from protocol.codec import Received
from protocol.messages import (
    CommandAck,
    CommandMsg,
    Event,
    Hello,
    ParamAck,
    ParamGet,
    Params,
    ParamSet,
    Telemetry,
    check_nudge,
    params_hash,
    position_hold,
)
from protocol.spec import (
    ARM_ARG_UNCONFIRMED_WIRING,
    MODE_NAMES,
    MOTOR_TEST_DUTY_MAX,
    NUDGE_MAX_M,
    Command,
    CommandStatus,
    EventCode,
    Fault,
    Mode,
    ParamSource,
    ParamStatus,
    ResetCause,
)
from protocol.spec import EventLevel as WireLevel

if TYPE_CHECKING:
    from groundstation.design.model import LinearModel

__all__ = [
    "CommandResult",
    "ParamResult",
    "ParamsSnapshot",
    "PositionHold",
    "RecordingStatus",
    "Session",
    "SessionOptions",
    "SessionSnapshot",
    "TelemetryWindow",
]

log = logging.getLogger(__name__)

_LEVELS: dict[int, EventLevel] = {
    WireLevel.DEBUG: "debug",
    WireLevel.INFO: "info",
    WireLevel.WARNING: "warning",
    WireLevel.ERROR: "error",
}


_LOG_LEVELS: dict[EventLevel, int] = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
}


@dataclass(frozen=True, slots=True)
class _Truth:
    t_ns: int
    truth: SimTruth


@dataclass(frozen=True, slots=True)
class _Emit:
    t_ns: int
    event: StationEvent


@dataclass(eq=False)
class _PendingCommand:
    request_id: int
    command: Command
    future: Future[CommandResult]
    sent_ns: int
    deadline_ns: int
    arg: float = 0.0


@dataclass(frozen=True, slots=True)
class PositionHold:
    """Position hold as the station knows it (``Session.position_hold()``).

    Attributes
    ----------
    active
        The robot runs the x terms: ARMED, the applied parameters have position
        hold, and no ENCODER_FALLBACK since ARM. NUDGE is refused otherwise.
    setpoint_m
        Sum of the accepted nudges since position hold began (ARM, or position
        hold turned on while ARMED): where the robot is told to stand, relative to
        where it began holding (m, + forward).
    origin_m
        The encoder x (mean of both wheels, m from the robot's boot, as the UI's
        position plot) of the first telemetry frame of this hold; ``None`` when not
        active. The setpoint in that plot is ``origin_m + setpoint_m``.
    encoder_fallback
        Dead wheels of an ENCODER_FALLBACK since ARM (1 left, 2 right, 3 both; 0: none).

    """

    active: bool
    setpoint_m: float
    origin_m: float | None
    encoder_fallback: int


_Inbox = LinkItem | _Truth | _Emit


def _mode(value: int) -> Mode | None:
    try:
        return Mode(value)
    except ValueError:
        return None


def _fault(value: int) -> Fault | None:
    try:
        return Fault(value)
    except ValueError:
        return None


def _enum_name(enum: type[EventCode] | type[ParamSource], value: int) -> str:
    try:
        return enum(value).name.lower()
    except ValueError:
        return f"code_{value}"


def _name_of(enum: type[IntEnum], value: int) -> str:
    try:
        return enum(value).name
    except ValueError:
        return f"#{value}"


def _event_detail(event: Event) -> str:
    """What a robot EVENT's ``arg``/``value`` mean, per ``EventCode``."""
    arg = event.arg
    details: dict[int, Callable[[], str]] = {
        EventCode.BOOT: lambda: f"reset cause {_name_of(ResetCause, arg)}",
        EventCode.MODE_CHANGE: lambda: f"mode {_name_of(Mode, arg).lower()}",
        EventCode.FAULT: lambda: f"fault {_name_of(Fault, arg)}",
        EventCode.PARAMS_APPLIED: lambda: f"hash 0x{arg & 0xFFFFFFFF:08x}",
        EventCode.PARAMS_REJECTED: lambda: f"field {field_name(arg) or arg}",
        EventCode.TX_OVERFLOW: lambda: f"{arg} frames dropped",
        EventCode.CALIBRATION_DONE: lambda: f"gyro bias {event.value:.3f} dps",
    }
    detail = details.get(event.code)
    if detail is not None:
        return detail()
    return f"arg {arg}, value {event.value:g}" if arg or event.value else ""


WIRING_UNCONFIRMED = (
    "ARM refused: this robot's wiring was never confirmed (run groundstation bringup, or "
    "give it a robot file whose [wiring] has confirmed = true)"
)
"""The one line for an ARM the robot (or the station's mirror) refuses with REFUSED_WIRING."""


class Session:
    """The station's state hub for one robot.

    Parameters
    ----------
    link
        The robot's port (a path or pyserial URL, or a full ``LinkConfig``).
    options
        Parameter, command and buffer settings.

    Notes
    -----
    Listeners are called from the session's thread; they must return quickly.
    The blocking calls (``set_params``, ``command`` and its shortcuts) must not be
    made from a listener: use ``submit_params`` / ``submit_command`` there.

    """

    def __init__(self, link: LinkConfig | str, *, options: SessionOptions | None = None) -> None:
        self._options = options if options is not None else SessionOptions()
        self._inbox: SimpleQueue[_Inbox] = SimpleQueue()
        self._link = Link(link, sink=self._inbox.put)
        self._lock = threading.RLock()
        self._listeners: list[SessionListener] = []
        self._ring = TelemetryRing(self._options.buffer_capacity)
        self._book = ParamsBook()
        self._gain_cache: GainCache = {}
        self._commands: dict[int, _PendingCommand] = {}
        self._request_ids = itertools.count(1)
        self._get_request_id: int | None = None
        self._hello: Hello | None = None
        self._mode: Mode | None = None
        self._fault: Fault | None = None
        self._telemetry: Telemetry | None = None
        self._telemetry_t_ns = 0
        self._enc_fallback = 0  # dead wheels of an ENCODER_FALLBACK since ARM
        self._hold_origin_m: float | None = None  # x where the current hold began
        self._nudge_m = 0.0  # accepted nudges since then
        self._truth: SimTruth | None = None
        self._recording = RecordingStatus()
        self._reboots = 0
        self._frames = 0
        self._events: deque[tuple[int, StationEvent]] = deque(maxlen=self._options.event_history)
        self._stats = self._link.stats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_stats_ns = 0

    # -- lifecycle ---------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The robot's port."""
        return self._link.url

    @property
    def options(self) -> SessionOptions:
        """The settings."""
        return self._options

    def start(self) -> Hello:
        """Open the link (waits for the robot's HELLO) and start the session thread.

        Raises
        ------
        LinkError
            Port missing or busy, no HELLO.
        ProtocolError
            The robot speaks another protocol version or spec.

        """
        if self._thread is not None:
            raise LinkError(f"session on {self.url} is already started")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="session", daemon=True)
        self._thread.start()
        try:
            return self._link.open()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Close the link, stop the thread, cancel what is unanswered (idempotent)."""
        self._link.close()
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._thread = None
        with self._lock:
            flight = self._book.in_flight
            if flight is not None:
                self._book.finish(
                    flight,
                    self._book.result(
                        flight, flight.params, "cancelled", ParamStatus.PENDING, "session closed"
                    ),
                )
            for pending in list(self._commands.values()):
                self._finish_command(pending, "cancelled", None, None, "session closed")

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- listeners and inputs -------------------------------------------------------------
    def add_listener(self, listener: SessionListener) -> None:
        """Call ``listener`` for every frame, event, stats period and sim truth from now on."""
        with self._lock:
            self._listeners = [*self._listeners, listener]

    def remove_listener(self, listener: SessionListener) -> None:
        """Stop calling ``listener``."""
        with self._lock:
            self._listeners = [x for x in self._listeners if x is not listener]

    def feed_truth(self, t_ns: int, truth: SimTruth) -> None:
        """The simulated plant's true state (simulation only); passed on to ``on_truth``."""
        self._inbox.put(_Truth(t_ns, truth))

    def set_recording_status(self, status: RecordingStatus) -> None:
        """The recorder says what it is doing (shown in the snapshot)."""
        with self._lock:
            self._recording = status

    def emit(self, level: EventLevel, source: str, code: str, text: str) -> None:
        """Raise a station event (e.g. the UI's ``push``); listeners get it in order."""
        self._inbox.put(_Emit(time.time_ns(), StationEvent(level, source, code, text)))

    # -- state -------------------------------------------------------------------------------
    def snapshot(self) -> SessionSnapshot:
        """Everything the UI shows, consistent, frozen."""
        with self._lock:
            return SessionSnapshot(
                t_ns=time.time_ns(),
                url=self.url,
                link_state=self._link.state,
                connected=self._link.connected,
                hello=self._hello,
                mode=self._mode,
                fault=self._fault,
                telemetry=self._telemetry,
                telemetry_t_ns=self._telemetry_t_ns,
                params=self._book.snapshot(),
                link=self._stats,
                recording=self._recording,
                truth=self._truth,
                reboots=self._reboots,
                events=tuple(self._events),
                frames=self._frames,
            )

    def position_hold(self) -> PositionHold:
        """Whether position hold runs, and the setpoint the nudges moved it to."""
        with self._lock:
            active = self._hold_origin_m is not None
            return PositionHold(
                active, self._nudge_m if active else 0.0, self._hold_origin_m, self._enc_fallback
            )

    def latest(self) -> Telemetry | None:
        """The newest TELEMETRY frame."""
        return self._telemetry

    def params_state(self) -> ParamsSnapshot:
        """Parameter state (desired / pending / applied / rejected)."""
        with self._lock:
            return self._book.snapshot()

    def link_stats(self) -> LinkStats:
        """Link statistics now (the snapshot holds the last period's)."""
        return self._link.stats()

    def window(
        self,
        duration_s: float,
        fields: Sequence[str] | None = None,
        *,
        max_points: int | None = None,
    ) -> TelemetryWindow:
        """The last ``duration_s`` of telemetry as arrays (see ``TelemetryRing.window``)."""
        return self._ring.window(duration_s, fields, max_points=max_points)

    # -- parameters ------------------------------------------------------------------------------
    def _next_request_id(self) -> int:
        while True:
            request_id = next(self._request_ids) & 0xFFFF
            if request_id:  # 0 is the link's own PING
                return request_id

    def submit_params(self, params: Params) -> Future[ParamResult]:
        """Check ``params`` and send them; the future resolves on the PARAM_ACK.

        Raises
        ------
        DesignError
            A value is not finite, outside its bounds, or the gains do not stabilise
            the nominal model: nothing is sent, ``rejected`` says why.

        """
        wire = params
        status, name, reason = check_params_station(
            params,
            model=self._check_model(params),
            rate_hz=float(params.loop_hz) if self._options.check_at_loop_rate else None,
            gain_cache=self._gain_cache,
        )
        if status == ParamStatus.OK:
            wire = to_wire(params)
        future: Future[ParamResult] = Future()
        with self._lock:
            book = self._book
            if status != ParamStatus.OK:
                book.reject(params, status, name, reason, station=True)
                self.emit("warning", "params", "params_rejected", f"not sent: {reason}")
                raise DesignError(reason)
            applied = book.applied
            if self._mode == Mode.ARMED and applied is not None and wire.loop_hz != applied.loop_hz:
                text = "loop_hz cannot change while ARMED (disarm first)"
                book.reject(wire, ParamStatus.REFUSED_MODE, "loop_hz", text, station=True)
                self.emit("warning", "params", "params_rejected", f"not sent: {text}")
                future.set_result(
                    book.result(
                        None, wire, "rejected", ParamStatus.REFUSED_MODE, text, field_="loop_hz"
                    )
                )
                return future
            previous = book.in_flight
            if previous is not None:
                book.finish(
                    previous,
                    book.result(
                        previous,
                        previous.params,
                        "superseded",
                        ParamStatus.PENDING,
                        "a newer parameter set replaced it",
                    ),
                )
            book.desired = wire
            book.reapply_needed = False
            flight = InFlight(self._next_request_id(), wire, future)
            book.in_flight = flight
            self._send_flight(flight, time.monotonic_ns())
        return future

    def _check_model(self, params: Params) -> LinearModel | None:
        """The nominal model the station checks ``params``' gains on."""
        o = self._options
        if o.model is not None or o.robot_models is None:
            return o.model
        reduced, full = o.robot_models
        return reduced if params.k_x == 0.0 and params.k_xdot == 0.0 else full

    def set_params(self, params: Params, *, timeout_s: float | None = None) -> ParamResult:
        """Check, send and wait for the PARAM_ACK (retries included).

        Parameters
        ----------
        params
            The whole set (``Params.defaults()`` and ``msgspec.structs.replace``).
        timeout_s
            Longest wait (s); default: every attempt's timeout plus a margin. When the
            port is gone the set stays pending (sent when it returns) and the result's
            outcome is ``pending``.

        Raises
        ------
        DesignError
            Refused by the station's checks: nothing was sent.

        """
        self._refuse_on_session_thread("set_params")
        future = self.submit_params(params)
        wait_s = timeout_s
        if wait_s is None:
            wait_s = self._options.param_ack_timeout_s * self._options.param_attempts + 0.5
        try:
            return future.result(timeout=wait_s)
        except FutureTimeout:
            with self._lock:
                flight = self._book.in_flight
                return self._book.result(
                    flight,
                    to_wire(params),
                    "pending",
                    ParamStatus.PENDING,
                    "no PARAM_ACK yet: still pending (sent when the robot is back)",
                )

    def set_gains(self, k: Sequence[float], *, timeout_s: float | None = None) -> ParamResult:
        """The desired set with new gains ``(k_x, k_xdot, k_phi, k_phidot)``; see ``set_params``."""
        if len(k) != 4:
            raise DesignError(f"K needs 4 gains (k_x, k_xdot, k_phi, k_phidot), got {len(k)}")
        with self._lock:
            base = self._book.desired or self._book.applied or Params.defaults()
        k_x, k_xdot, k_phi, k_phidot = (float(v) for v in k)
        params = msgspec.structs.replace(
            base, k_x=k_x, k_xdot=k_xdot, k_phi=k_phi, k_phidot=k_phidot
        )
        return self.set_params(params, timeout_s=timeout_s)

    def reapply_params(self, *, timeout_s: float | None = None) -> ParamResult:
        """Send the desired set again (after a reboot, when ``auto_reapply`` is off).

        Raises
        ------
        LinkError
            Nothing desired yet.

        """
        with self._lock:
            desired = self._book.desired
        if desired is None:
            raise LinkError("no desired parameter set to re-apply")
        return self.set_params(desired, timeout_s=timeout_s)

    def request_params(self) -> None:
        """Ask the robot for its current parameters (PARAM_GET); ``applied`` follows."""
        with self._lock:
            self._send_param_get()

    def _send_param_get(self) -> None:
        request_id = self._next_request_id()
        try:
            self._link.send(ParamGet(request_id))
        except LinkError as exc:
            log.debug("PARAM_GET not sent: %s", exc)
            return
        self._get_request_id = request_id

    def _send_flight(self, flight: InFlight, now_ns: int) -> None:
        """(Re-)send the PARAM_SET in flight; without a link it waits for the reconnect."""
        try:
            self._link.send(ParamSet(flight.request_id, flight.params))
        except LinkError as exc:
            log.debug("PARAM_SET %d queued: %s", flight.request_id, exc)
            flight.deadline_ns = 0
            return
        flight.attempts += 1
        if not flight.first_sent_ns:
            flight.first_sent_ns = now_ns
        flight.deadline_ns = now_ns + int(self._options.param_ack_timeout_s * 1e9)

    # -- commands ------------------------------------------------------------------------------
    def _station_refusal(
        self, command: Command, arg: float = 0.0
    ) -> tuple[CommandStatus, str] | None:
        """The firmware's command rules (``firmware/core/robot.c``, ``ctrl.c``), before sending.

        PING is answered in every mode; in FAULT only DISARM acts; ARM needs READY and
        the tilt inside the arm window (a NaN tilt is outside); CALIBRATE, SAVE_PARAMS
        and REBOOT are refused while ARMED; NUDGE needs position hold running, then a
        finite ``arg`` within ``+-NUDGE_MAX_M`` (the firmware's order); a motor test
        needs READY or DISARMED and ``|arg| <= MOTOR_TEST_DUTY_MAX``.
        """
        mode = self._mode
        if command == Command.PING:
            return None
        if mode == Mode.FAULT and command != Command.DISARM:
            fault = self._fault.name if self._fault is not None else "?"
            return CommandStatus.REFUSED_FAULT, f"robot in FAULT ({fault}): only DISARM"
        if mode == Mode.ARMED and command in (
            Command.CALIBRATE,
            Command.SAVE_PARAMS,
            Command.REBOOT,
        ):
            return CommandStatus.REFUSED_MODE, f"{command.name} is refused while ARMED"
        if command == Command.NUDGE:
            return self._nudge_refusal(arg)
        if command == Command.ARM:
            return self._arm_refusal(arg)
        return self._motor_test_refusal(command, arg)

    def _motor_test_refusal(self, command: Command, arg: float) -> tuple[CommandStatus, str] | None:
        if command not in (Command.MOTOR_TEST_LEFT, Command.MOTOR_TEST_RIGHT):
            return None
        mode = self._mode
        if mode not in (Mode.READY, Mode.DISARMED):
            name = MODE_NAMES.get(mode, "unknown") if mode is not None else "unknown"
            return (
                CommandStatus.REFUSED_MODE,
                f"{command.name} needs mode ready or disarmed (robot is {name})",
            )
        if not abs(arg) <= MOTOR_TEST_DUTY_MAX:  # written so that NaN is refused too
            return (
                CommandStatus.INVALID_ARG,
                f"motor test duty {arg:g} beyond +-{MOTOR_TEST_DUTY_MAX:g}",
            )
        return None

    def _arm_refusal(self, arg: float) -> tuple[CommandStatus, str] | None:
        mode = self._mode
        if mode != Mode.READY:
            name = MODE_NAMES.get(mode, "unknown") if mode is not None else "unknown"
            return CommandStatus.REFUSED_MODE, f"ARM needs mode ready (robot is {name})"
        applied = self._book.applied
        if (
            applied is not None
            and not applied.wiring_confirmed
            and arg != ARM_ARG_UNCONFIRMED_WIRING
        ):
            return CommandStatus.REFUSED_WIRING, WIRING_UNCONFIRMED
        latest = self._telemetry
        if applied is not None and latest is not None:
            angle = latest.kf_angle_deg
            window = applied.arm_window_deg
            if not -window <= angle <= window:  # written so that NaN is refused too
                return (
                    CommandStatus.REFUSED_TILT,
                    f"tilt {angle:.1f} deg outside the arm window (+-{window:g} deg)",
                )
        return None

    def _nudge_refusal(self, arg: float) -> tuple[CommandStatus, str] | None:
        if self._hold_origin_m is None:
            mode = self._mode
            applied = self._book.applied
            if mode != Mode.ARMED:
                name = MODE_NAMES.get(mode, "unknown") if mode is not None else "unknown"
                why = f"robot is {name}"
            elif applied is None:
                why = "the robot's parameters are not known yet"
            elif not position_hold(applied):
                why = "the robot runs the paper's 2-state law"
            elif self._enc_fallback:
                why = "encoder fallback: the 2-state law until disarmed"
            else:
                why = "waiting for the robot's telemetry"
            return CommandStatus.REFUSED_MODE, f"NUDGE needs position hold while ARMED ({why})"
        applied = self._book.applied
        if applied is not None and applied.k_x == 0.0:
            # The robot takes it (its x terms run on a weight alone) and moves nothing.
            why = "K_x = 0: a setpoint moves nothing"
            return CommandStatus.REFUSED_MODE, f"NUDGE needs position hold while ARMED ({why})"
        if not math.isfinite(arg):
            return CommandStatus.INVALID_ARG, f"nudge {arg} m is not a finite distance"
        if check_nudge(arg) != CommandStatus.OK:
            return (
                CommandStatus.INVALID_ARG,
                f"nudge {arg:g} m beyond +-{NUDGE_MAX_M:.2f} m per command",
            )
        return None

    def submit_command(self, command: Command, *, arg: float = 0.0) -> Future[CommandResult]:
        """Send a command (after the station's mirror of the firmware's rules).

        The future resolves on the COMMAND_ACK, a timeout, or the link going down.
        """
        future: Future[CommandResult] = Future()
        with self._lock:
            refusal = self._station_refusal(command, arg)
            if refusal is not None:
                status, text = refusal
                self.emit("warning", "command", "command_refused", f"{command.name}: {text}")
                future.set_result(
                    CommandResult(command, "refused", status, self._mode, text, None, None, True)
                )
                return future
            request_id = self._next_request_id()
            now_ns = time.monotonic_ns()
            try:
                self._link.send(CommandMsg(request_id, int(command), float(arg)))
            except LinkError as exc:
                future.set_result(
                    CommandResult(
                        command, "not_connected", None, self._mode, str(exc), None, None, True
                    )
                )
                return future
            self._commands[request_id] = _PendingCommand(
                request_id,
                command,
                future,
                now_ns,
                now_ns + int(self._options.command_timeout_s * 1e9),
                float(arg),
            )
        return future

    def command(self, command: Command, *, arg: float = 0.0) -> CommandResult:
        """Send a command and wait for its COMMAND_ACK (or the timeout)."""
        self._refuse_on_session_thread("command")
        future = self.submit_command(command, arg=arg)
        return future.result(timeout=self._options.command_timeout_s + 2.0)

    def arm(self, *, unconfirmed_wiring: bool = False) -> CommandResult:
        """ARM (only in READY, near upright, with the robot's wiring confirmed).

        ``unconfirmed_wiring`` is the expert override: it arms a robot whose wiring was
        never confirmed (``ARM_ARG_UNCONFIRMED_WIRING``), as it is wired.
        """
        return self.command(
            Command.ARM, arg=ARM_ARG_UNCONFIRMED_WIRING if unconfirmed_wiring else 0.0
        )

    def disarm(self) -> CommandResult:
        """DISARM (also clears a FAULT)."""
        return self.command(Command.DISARM)

    def calibrate(self) -> CommandResult:
        """CALIBRATE the gyro bias (robot still)."""
        return self.command(Command.CALIBRATE)

    def reset_j(self) -> CommandResult:
        """Zero the accumulated cost J."""
        return self.command(Command.RESET_J)

    def save_params(self) -> CommandResult:
        """Write the applied parameters to EEPROM."""
        return self.command(Command.SAVE_PARAMS)

    def reboot(self) -> CommandResult:
        """Reboot the robot (its parameters become the EEPROM ones)."""
        return self.command(Command.REBOOT)

    def ping(self) -> CommandResult:
        """PING: a round trip through the robot's command path."""
        return self.command(Command.PING)

    def nudge(self, distance_m: float) -> CommandResult:
        """Move the position-hold setpoint by ``distance_m`` (+ forward; at most +-NUDGE_MAX_M).

        Only while ARMED with position hold running (see :meth:`position_hold`); the
        robot then drives to the new setpoint. Nudges add up until the next ARM.
        """
        return self.command(Command.NUDGE, arg=distance_m)

    def _finish_command(
        self,
        pending: _PendingCommand,
        outcome: str,
        status: CommandStatus | None,
        mode: Mode | None,
        reason: str,
        *,
        now_ns: int = 0,
    ) -> None:
        self._commands.pop(pending.request_id, None)
        if pending.future.done():
            return
        rtt = (now_ns - pending.sent_ns) * 1e-9 if now_ns else None
        result = CommandResult(
            pending.command,
            outcome,  # type: ignore[arg-type]  # one of CommandOutcome, by the callers
            status,
            mode,
            reason,
            pending.request_id,
            rtt,
            outcome not in ("ok", "refused"),
        )
        pending.future.set_result(result)

    def _refuse_on_session_thread(self, name: str) -> None:
        if threading.current_thread() is self._thread:
            raise RuntimeError(f"{name}() would block the session thread: use submit_*()")

    # -- the session thread -------------------------------------------------------------------
    def _run(self) -> None:
        tick_s = 0.01
        while not self._stop.is_set():
            try:
                item = self._inbox.get(timeout=tick_s)
            except Empty:
                item = None
            try:
                if item is not None:
                    self._handle(item)
                self._tick()
            except Exception:  # a bad frame or listener must not stop the hub
                log.exception("session failed handling %r", type(item).__name__)

    def _handle(self, item: _Inbox) -> None:
        if isinstance(item, FramesReceived):
            self._on_frames(item)
        elif isinstance(item, LinkUp):
            self._on_link_up(item)
        elif isinstance(item, LinkDown):
            self._on_link_down(item)
        elif isinstance(item, RobotRebooted):
            self._on_reboot(item.t_ns, item.hello, item.reason)
        elif isinstance(item, LinkProblem):
            self._event(item.t_ns, "error", "link", "link_problem", item.text)
        elif isinstance(item, _Truth):
            with self._lock:
                self._truth = item.truth
            for listener in self._listeners:
                self._call(listener.on_truth, item.t_ns, item.truth)
        else:
            self._event(
                item.t_ns, item.event.level, item.event.source, item.event.code, item.event.text
            )

    def _call(self, method: Callable[..., None], *args: object) -> None:
        try:
            method(*args)
        except Exception:
            log.exception("listener %r failed", method)

    def _event(self, t_ns: int, level: EventLevel, source: str, code: str, text: str) -> None:
        event = StationEvent(level, source, code, text)
        with self._lock:
            self._events.append((t_ns, event))
        log.log(_LOG_LEVELS[level], "%s/%s: %s", source, code, text)
        for listener in self._listeners:
            self._call(listener.on_event, t_ns, event)

    def _on_frames(self, item: FramesReceived) -> None:
        t_ns = item.t_ns
        for received in item.frames:
            message = received.message
            if isinstance(message, Telemetry):
                self._on_telemetry(t_ns, received.seq, message)
            elif isinstance(message, Hello):
                self._on_hello(t_ns, message)
            elif isinstance(message, ParamAck):
                self._on_param_ack(t_ns, message)
            elif isinstance(message, CommandAck):
                self._on_command_ack(t_ns, message)
            elif isinstance(message, Event):
                self._on_robot_event(t_ns, message)
            self._deliver(t_ns, received)

    def _deliver(self, t_ns: int, received: Received) -> None:
        self._frames += 1
        for listener in self._listeners:
            try:
                listener.on_received(t_ns, received)
            except Exception:
                log.exception("listener %r failed on a frame", listener)

    def _set_mode(self, t_ns: int, mode_value: int, fault_value: int) -> None:
        """The one owner of the mode and fault lines, whoever told first.

        The robot's MODE_CHANGE and FAULT events, its telemetry and its HELLO all
        report the same transition; only the first that knows it says it, once: a
        fault as one line that names the fault ("fault OVERRUN (mode fault)"), any
        other mode as "mode ready".
        """
        mode, fault = _mode(mode_value), _fault(fault_value)
        old_mode, old_fault = self._mode, self._fault
        if mode == old_mode and fault == old_fault:
            return
        with self._lock:
            self._mode, self._fault = mode, fault
            if mode != old_mode:
                # The firmware ends a fallback at every transition (and restarts x at ARM).
                self._enc_fallback = 0
                self._hold_origin_m = None
        if fault != old_fault and fault not in (None, Fault.NONE):
            where = f" (mode {MODE_NAMES[mode]})" if mode is not None else ""
            self._event(t_ns, "error", "robot", "fault", f"fault {fault.name}{where}")
        elif mode != old_mode and mode is not None:
            self._event(t_ns, "info", "robot", "mode", f"mode {MODE_NAMES[mode]}")

    def _on_telemetry(self, t_ns: int, seq: int, telemetry: Telemetry) -> None:
        self._ring.append(t_ns, seq, telemetry)
        self._telemetry = telemetry
        self._telemetry_t_ns = t_ns
        if telemetry.mode != self._mode or telemetry.fault != self._fault:
            self._set_mode(t_ns, telemetry.mode, telemetry.fault)
        if (self._hold_origin_m is None) == (self._mode == Mode.ARMED):
            self._track_hold(telemetry)

    def _track_hold(self, telemetry: Telemetry) -> None:
        """Start or end the station's view of a hold.

        Called only on ARMED frames without a hold and on other frames with one, so
        the common frame costs one compare.
        """
        applied = self._book.applied
        runs = (
            self._mode == Mode.ARMED
            and applied is not None
            and position_hold(applied)
            and not self._enc_fallback
        )
        with self._lock:
            if runs and applied is not None and self._hold_origin_m is None:
                # x is 0 here on the robot: its setpoint is this spot, before any nudge.
                cpr = max(applied.enc_cpr, 1)
                counts = telemetry.enc_left + telemetry.enc_right
                self._hold_origin_m = counts * math.pi * applied.wheel_radius_m / cpr
                self._nudge_m = 0.0
            elif not runs:
                self._hold_origin_m = None

    def _on_hello(self, t_ns: int, hello: Hello) -> None:
        with self._lock:
            self._hello = hello
            book = self._book
            old = book.robot_hash
            book.robot_hash = hello.param_hash
            changed = old is not None and old != hello.param_hash
            if changed and book.in_flight is None and hello.param_hash != book.applied_hash:
                # Parameters changed on the robot without an ack we saw: learn them.
                self._send_param_get()
        self._set_mode(t_ns, hello.mode, hello.fault)

    def _on_param_ack(self, t_ns: int, ack: ParamAck) -> None:
        now_ns = time.monotonic_ns()
        with self._lock:
            was_get = ack.request_id == self._get_request_id
            if was_get:
                self._get_request_id = None
            _, result = self._book.on_ack(ack, now_ns)
            if was_get and self._book.desired is None:
                self._book.desired = ack.params
            applied = self._book.applied
            if applied is not None and not position_hold(applied):
                self._hold_origin_m = None  # the x terms are off: no setpoint any more
        if result is None:
            return
        if result.ok:
            self._event(
                t_ns,
                "info",
                "params",
                "params_applied",
                f"parameters applied (hash 0x{ack.param_hash:08x}, "
                f"{(result.round_trip_s or 0) * 1e3:.1f} ms)",
            )
        else:
            self._event(t_ns, "warning", "params", "params_rejected", result.reason)

    def _on_command_ack(self, t_ns: int, ack: CommandAck) -> None:
        now_ns = time.monotonic_ns()
        mode = _mode(ack.mode)
        with self._lock:
            pending = self._commands.get(ack.request_id)
            if pending is None:
                return
            try:
                status: CommandStatus | None = CommandStatus(ack.status)
            except ValueError:
                status = None
            ok = status == CommandStatus.OK
            reason = (
                "ok"
                if ok
                else WIRING_UNCONFIRMED
                if status == CommandStatus.REFUSED_WIRING
                else f"robot refused: {status.name if status else ack.status}"
            )
            nudged = ok and pending.command == Command.NUDGE
            if nudged:
                self._nudge_m += pending.arg
            setpoint_m = self._nudge_m
            self._finish_command(
                pending, "ok" if ok else "refused", status, mode, reason, now_ns=now_ns
            )
        if nudged:
            self._event(
                t_ns,
                "info",
                "command",
                "nudge",
                f"NUDGE {pending.arg * 100:+.1f} cm: setpoint {setpoint_m * 100:+.1f} cm "
                "from where position hold began",
            )
        if not ok:
            self._event(
                t_ns, "warning", "command", "command_refused", f"{pending.command.name}: {reason}"
            )

    def _on_robot_event(self, t_ns: int, event: Event) -> None:
        if event.code == EventCode.MODE_CHANGE:
            if event.arg != Mode.FAULT:  # a fault's line waits for its FAULT event (or frame)
                fault = self._fault if event.arg == self._mode else Fault.NONE
                self._set_mode(t_ns, event.arg, int(fault or Fault.NONE))
            return
        if event.code == EventCode.FAULT:
            self._set_mode(t_ns, Mode.FAULT, event.arg)
            return
        if event.code == EventCode.ENCODER_FALLBACK:
            with self._lock:
                self._enc_fallback = event.arg or 3
                self._hold_origin_m = None  # the robot dropped the x terms until DISARM
        level = _LEVELS.get(event.level, "info")
        if event.code == EventCode.PARAMS_APPLIED:
            level = "debug"  # the station's own line says it, with the round trip
        code = _enum_name(EventCode, event.code)
        text = event.text or code.replace("_", " ")
        detail = _event_detail(event)
        self._event(t_ns, level, "robot", code, f"{text}: {detail}" if detail else text)

    def _on_link_up(self, item: LinkUp) -> None:
        self._next_stats_ns = 0  # the snapshot's link stats follow at once
        hello = item.hello
        with self._lock:
            self._hello = hello
        self._set_mode(item.t_ns, hello.mode, hello.fault)
        verb = "reconnected" if item.reconnect else "connected"
        self._event(
            item.t_ns, "info", "link", verb, f"{verb} to {self.url}: {describe_hello(hello)}"
        )
        if item.reboot_reason is not None:
            self._on_reboot(item.t_ns, hello, item.reboot_reason)
            return
        with self._lock:
            book = self._book
            book.robot_hash = hello.param_hash
            verify = book.applied_hash is not None
            matches = hello.param_hash == book.applied_hash
            self._send_param_get()
            flight = book.in_flight
            if flight is not None:
                flight.attempts = 0
                self._send_flight(flight, time.monotonic_ns())
        if verify and matches:
            self._event(
                item.t_ns,
                "info",
                "params",
                "params_verified",
                f"robot's parameters verified (hash 0x{hello.param_hash:08x})",
            )
        elif verify:
            self._event(
                item.t_ns,
                "warning",
                "params",
                "params_mismatch",
                f"robot's parameter hash 0x{hello.param_hash:08x} differs from the applied "
                f"0x{book.applied_hash or 0:08x}: reading them back",
            )
        if flight is not None:
            self._event(
                item.t_ns,
                "info",
                "params",
                "params_resent",
                f"re-sent pending parameters (request {flight.request_id})",
            )

    def _on_link_down(self, item: LinkDown) -> None:
        self._next_stats_ns = 0
        with self._lock:
            for pending in list(self._commands.values()):
                self._finish_command(pending, "not_connected", None, self._mode, item.reason)
        self._event(item.t_ns, "warning", "link", "disconnected", item.reason)

    def _on_reboot(self, t_ns: int, hello: Hello, reason: str) -> None:
        """The robot restarted: it runs its boot parameters; re-apply only if configured."""
        source = _enum_name(ParamSource, hello.param_source)
        with self._lock:
            self._reboots += 1
            self._hello = hello
            book = self._book
            book.robot_hash = hello.param_hash
            book.applied = None
            book.applied_hash = None
            for pending in list(self._commands.values()):
                self._finish_command(pending, "cancelled", None, None, "robot rebooted")
            flight = book.in_flight
            if flight is not None:
                book.finish(
                    flight,
                    book.result(
                        flight,
                        flight.params,
                        "cancelled",
                        ParamStatus.PENDING,
                        "robot rebooted before acknowledging",
                    ),
                )
            desired = book.desired
            differs = desired is not None and params_hash(desired) != hello.param_hash
            reapply = differs and self._options.auto_reapply
            book.reapply_needed = differs and not reapply
            self._send_param_get()
        self._set_mode(t_ns, hello.mode, hello.fault)
        self._event(
            t_ns,
            "warning",
            "robot",
            "reboot",
            f"{reason}; parameters from {source} (hash 0x{hello.param_hash:08x})",
        )
        if reapply and desired is not None:
            self._event(
                t_ns,
                "info",
                "params",
                "params_reapply",
                "re-applying the station's parameters (auto_reapply)",
            )
            try:
                self.submit_params(desired)
            except DesignError as exc:  # cannot happen for a set that passed before
                self._event(t_ns, "error", "params", "params_rejected", str(exc))
        elif differs:
            self._event(
                t_ns,
                "warning",
                "params",
                "reapply_needed",
                "the robot runs other parameters than the station's desired set: "
                "re-apply them (Session.reapply_params) or keep the robot's",
            )

    def _tick(self) -> None:
        now_ns = time.monotonic_ns()
        with self._lock:
            flight = self._book.in_flight
            if flight is not None:
                self._check_flight(flight, now_ns)
            for pending in list(self._commands.values()):
                if now_ns > pending.deadline_ns:
                    self._finish_command(
                        pending,
                        "timeout",
                        None,
                        self._mode,
                        f"no COMMAND_ACK within {self._options.command_timeout_s:g} s",
                    )
                    self.emit(
                        "warning",
                        "command",
                        "command_timeout",
                        f"{pending.command.name}: no COMMAND_ACK",
                    )
        if now_ns >= self._next_stats_ns:
            self._next_stats_ns = now_ns + int(self._options.stats_period_s * 1e9)
            stats = self._link.stats()
            with self._lock:
                self._stats = stats
            t_ns = time.time_ns()
            for listener in self._listeners:
                self._call(listener.on_link_stats, t_ns, stats)

    def _check_flight(self, flight: InFlight, now_ns: int) -> None:
        if not self._link.connected:
            return  # queued: re-sent on the reconnect, attempts untouched
        if flight.deadline_ns == 0:
            self._send_flight(flight, now_ns)
            return
        if now_ns <= flight.deadline_ns:
            return
        if flight.attempts < self._options.param_attempts:
            self._send_flight(flight, now_ns)
            return
        book = self._book
        text = f"no PARAM_ACK after {flight.attempts} attempts"
        book.finish(
            flight,
            book.result(flight, flight.params, "timeout", ParamStatus.PENDING, text, now_ns=now_ns),
        )
        self.emit("error", "params", "params_timeout", text)
        self._send_param_get()
