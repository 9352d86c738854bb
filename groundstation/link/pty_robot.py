"""A small stand-in robot that speaks the wire protocol on a pseudo-terminal.

It is a test peer, not a mock of pyserial: the station opens the pty slave
through pyserial like any port, and this peer answers on the master with
frames built by the real codec. It streams TELEMETRY and HELLO heartbeats,
validates and acknowledges PARAM_SET/PARAM_GET the way the firmware does
(``protocol.messages.check_params``), runs the firmware's command rules
(``firmware/core/robot.c``: PING always, only DISARM in FAULT, ARM only in
READY inside the arm window, no CALIBRATE/SAVE/REBOOT while ARMED, NUDGE only
while ARMED with position hold running and within +-NUDGE_MAX_M), and can
misbehave on purpose: drop or corrupt frames, reboot, be unplugged and
plugged back in.

The port is a symlink to the current pty slave, so that an unplug (remove
the link, close the master) and a replug (new pty, atomic ``os.replace`` of
the link) look to the station like a USB adapter going away and coming back
(LINK-NOTES.md). Not for production use: the real robot is the firmware, and
its stand-in the simulated robot (``groundstation.sim``).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

import msgspec

from protocol import codec
from protocol.frame import cobs_decode, cobs_encode, seal
from protocol.messages import (
    FIELD_NOT_APPLICABLE,
    CommandAck,
    CommandMsg,
    Event,
    Hello,
    Message,
    ParamAck,
    ParamGet,
    Params,
    ParamSet,
    Telemetry,
    check_nudge,
    check_params,
    params_hash,
    position_hold,
)
from protocol.spec import (
    ARM_ARG_UNCONFIRMED_WIRING,
    CRC_SIZE,
    MOTOR_TEST_DUTY_MAX,
    PARAM_FIELDS,
    PROTOCOL_VERSION,
    SPEC_HASH,
    Command,
    CommandStatus,
    EventCode,
    EventLevel,
    Fault,
    Mode,
    ParamSource,
    ParamStatus,
    ResetCause,
)

__all__ = ["PtyRobot"]

_ARMED_FROZEN = ("loop_hz", "imu_mount", "wiring_reversed")
"""Parameters the firmware refuses to change while ARMED (REFUSED_MODE), in table order."""
_FIELD_INDEX = {p.name: i for i, p in enumerate(PARAM_FIELDS)}

log = logging.getLogger(__name__)


class PtyRobot:
    """A protocol-speaking peer on a pty behind the symlink ``port_path``.

    Parameters
    ----------
    port_path
        Where the symlink to the pty slave is made (the "device" the station opens).
    telemetry_hz
        TELEMETRY rate (Hz); 0 sends none.
    hello_period_s
        Heartbeat period (s), 1 s as the firmware.
    mode
        Initial mode.
    spec_hash, proto_version
        What HELLO claims (change them to play an incompatible robot).
    t_us_clock
        Source of TELEMETRY ``t_us`` (robot microseconds, wrapped to u32 by the peer);
        by default the robot's uptime.
    answer_ping_with_hello
        Also send a HELLO after acknowledging a PING.
    wiring_confirmed
        Boot with the wiring confirmed, as the simulated robot does (robot.elf's EEPROM
        preset); False plays a real robot without a saved image, which refuses ARM with
        REFUSED_WIRING until a PARAM_SET sets ``wiring_confirmed`` (or ARM's override).

    """

    def __init__(
        self,
        port_path: str | Path,
        *,
        telemetry_hz: float = 500.0,
        hello_period_s: float = 1.0,
        mode: Mode = Mode.READY,
        spec_hash: int = SPEC_HASH,
        proto_version: int = PROTOCOL_VERSION,
        t_us_clock: Callable[[], int] | None = None,
        answer_ping_with_hello: bool = True,
        wiring_confirmed: bool = True,
    ) -> None:
        self.port_path = Path(port_path)
        self.telemetry_hz = telemetry_hz
        self.hello_period_s = hello_period_s
        self.spec_hash = spec_hash
        self.proto_version = proto_version
        self.answer_ping_with_hello = answer_ping_with_hello
        self._t_us_clock = t_us_clock
        self._lock = threading.RLock()
        self._boot_wiring_confirmed = int(wiring_confirmed)
        self.params = self._boot_params()
        self.mode = mode
        self.fault = Fault.NONE
        self.tilt_deg = 0.0
        self.reset_cause = ResetCause.POWER_ON
        self.param_source = ParamSource.DEFAULTS
        self.ack_params = True
        self.ack_commands = True
        #: The dead wheels of an encoder fallback since ARM (0: none), see ``encoder_fallback``.
        self.enc_fallback = 0
        #: The position setpoint (m) the accepted NUDGEs moved since the x terms came in.
        self.nudge_setpoint_m = 0.0
        #: Refuse every PARAM_SET with this status (and field 0), to test the rejection path.
        self.force_param_status: ParamStatus | None = None
        #: Every frame the station sent, decoded, in order.
        self.received: list[Message] = []
        #: Every raw byte the station sent.
        self.received_bytes = bytearray()
        self.sent_frames = 0
        self.dropped_on_purpose = 0
        self.corrupted_on_purpose = 0
        self.write_failures = 0
        self._drop_next = 0
        self._corrupt_next = 0
        self._seq = 0
        self._boot_mono_ns = time.monotonic_ns()
        self._master: int | None = None
        self._slave: int | None = None
        self._decoder = codec.StreamDecoder()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._send_hello_now = True
        self._on_receive: list[Callable[[Message], None]] = []

    # -- lifecycle ------------------------------------------------------------------
    def start(self) -> PtyRobot:
        """Create the pty and the symlink, start streaming (boot HELLO first)."""
        self._plug()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="pty-robot", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop streaming, close the pty, remove the symlink."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.unplug()

    def __enter__(self) -> PtyRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _plug(self) -> None:
        master, slave = os.openpty()
        # Raw from the start: a fresh pty echoes (ECHO, ECHOCTL) what the robot sends
        # until the station's pyserial configures it, and that echo would come back
        # to the robot as a long run of bytes without a delimiter.
        tty.setraw(slave)
        os.set_blocking(master, False)
        tmp = self.port_path.with_name(self.port_path.name + ".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(os.ttyname(slave), tmp)
        with self._lock:
            self._master, self._slave = master, slave
            self._decoder = codec.StreamDecoder()
        os.replace(tmp, self.port_path)

    def unplug(self) -> None:
        """Remove the symlink and close the pty: the station's reads fail (EIO)."""
        with contextlib.suppress(FileNotFoundError):
            self.port_path.unlink()
        with self._lock:
            master, slave = self._master, self._slave
            self._master = self._slave = None
        for fd in (master, slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def replug(self, *, reboot: bool = False) -> None:
        """A new pty behind the same path; ``reboot`` also restarts the robot (DTR)."""
        if reboot:
            self.reboot(ResetCause.EXTERNAL)
        self._plug()

    def _boot_params(self) -> Params:
        return msgspec.structs.replace(
            Params.defaults(), wiring_confirmed=self._boot_wiring_confirmed
        )

    def reboot(self, cause: ResetCause = ResetCause.SOFTWARE) -> None:
        """Restart: uptime, sequence and parameters back to boot values, boot HELLO."""
        with self._lock:
            self._boot_mono_ns = time.monotonic_ns()
            self._seq = 0
            self.reset_cause = cause
            self.params = self._boot_params()
            self.param_source = ParamSource.DEFAULTS
            self.mode = Mode.DISARMED
            self.fault = Fault.NONE
            self._send_hello_now = True

    # -- misbehaving on purpose --------------------------------------------------------
    def drop_next(self, count: int) -> None:
        """Skip the next ``count`` frames (their sequence numbers are used up)."""
        with self._lock:
            self._drop_next += count

    def corrupt_next(self, count: int) -> None:
        """Flip one payload bit of each of the next ``count`` frames (CRC errors)."""
        with self._lock:
            self._corrupt_next += count

    def send_raw(self, data: bytes) -> None:
        """Write bytes as they are."""
        with self._lock:
            self._write(data)

    def send(self, message: Message) -> None:
        """Send one message with the next sequence number."""
        with self._lock:
            self._send(message)

    def on_receive(self, callback: Callable[[Message], None]) -> None:
        """Call ``callback`` (from the peer's thread) for every message from the station."""
        self._on_receive.append(callback)

    # -- state ---------------------------------------------------------------------------
    def uptime_ms(self) -> int:
        """Milliseconds since the last boot."""
        return (time.monotonic_ns() - self._boot_mono_ns) // 1_000_000

    def hello(self) -> Hello:
        """The HELLO this robot would send now."""
        with self._lock:
            return Hello(
                proto_version=self.proto_version,
                fw_major=0,
                fw_minor=1,
                fw_patch=0,
                spec_hash=self.spec_hash,
                param_hash=params_hash(self.params),
                loop_hz=self.params.loop_hz,
                uptime_ms=self.uptime_ms() & 0xFFFFFFFF,
                param_source=int(self.param_source),
                reset_cause=int(self.reset_cause),
                mode=int(self.mode),
                fault=int(self.fault),
            )

    def param_sets(self) -> list[ParamSet]:
        """The PARAM_SETs the station sent."""
        with self._lock:
            return [m for m in self.received if isinstance(m, ParamSet)]

    def commands(self) -> list[CommandMsg]:
        """The COMMANDs the station sent."""
        with self._lock:
            return [m for m in self.received if isinstance(m, CommandMsg)]

    # -- the loop ------------------------------------------------------------------------
    def _t_us(self) -> int:
        if self._t_us_clock is not None:
            return self._t_us_clock() & 0xFFFFFFFF
        return ((time.monotonic_ns() - self._boot_mono_ns) // 1000) & 0xFFFFFFFF

    def _telemetry(self) -> Telemetry:
        return Telemetry(
            t_us=self._t_us(),
            ax=0,
            ay=0,
            az=16384,
            gx=0,
            gy=0,
            gz=0,
            acc_angle_deg=self.tilt_deg,
            gyro_rate_dps=0.0,
            kf_angle_deg=self.tilt_deg,
            kf_bias_dps=0.0,
            enc_left=0,
            enc_right=0,
            u=0.0,
            J=0.0,
            mode=int(self.mode),
            fault=int(self.fault),
            loop_us=700,
            overruns=0,
            tx_dropped=0,
        )

    def _run(self) -> None:
        period_s = 1.0 / self.telemetry_hz if self.telemetry_hz > 0 else 0.01
        next_s = time.monotonic()
        next_hello_s = next_s
        while not self._stop.is_set():
            now_s = time.monotonic()
            with self._lock:
                self._read_station()
                if self._send_hello_now or now_s >= next_hello_s:
                    self._send_hello_now = False
                    self._send(self.hello())
                    next_hello_s = now_s + self.hello_period_s
                if self.telemetry_hz > 0:
                    self._send(self._telemetry())
            next_s += period_s
            delay_s = next_s - time.monotonic()
            if delay_s > 0:
                time.sleep(delay_s)
            elif delay_s < -0.1:
                next_s = time.monotonic()  # fell behind (loaded host): do not burst

    def _write(self, data: bytes) -> bool:
        master = self._master
        if master is None:
            self.write_failures += 1
            return False
        try:
            os.write(master, data)
        except OSError as exc:
            # Nobody reading (buffer full) or the slave closed: dropped, like a TX overflow.
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                log.debug("pty write failed: %s", exc)
            self.write_failures += 1
            return False
        return True

    def _send(self, message: Message) -> None:
        seq = self._seq
        self._seq = (seq + 1) & 0xFFFF
        if self._drop_next:
            self._drop_next -= 1
            self.dropped_on_purpose += 1
            return
        frame = codec.encode(message, seq)
        if self.proto_version != PROTOCOL_VERSION:
            frame = _with_version(frame, self.proto_version)
        if self._corrupt_next:
            self._corrupt_next -= 1
            self.corrupted_on_purpose += 1
            frame = _flip_payload_bit(frame)
        if self._write(frame):
            self.sent_frames += 1

    def _read_station(self) -> None:
        master = self._master
        if master is None:
            return
        try:
            data = os.read(master, 65536)
        except OSError:
            return  # EAGAIN: nothing; EIO: no station has the slave open
        self.received_bytes += data
        for received in self._decoder.feed(data):
            message = received.message
            self.received.append(message)
            for callback in self._on_receive:
                callback(message)
            self._handle(message)

    def _handle(self, message: Message) -> None:
        if isinstance(message, ParamSet):
            self._param_set(message)
        elif isinstance(message, ParamGet):
            if self.ack_params:
                self._send(
                    ParamAck(
                        message.request_id,
                        int(ParamStatus.OK),
                        FIELD_NOT_APPLICABLE,
                        self.params,
                        params_hash(self.params),
                    )
                )
        elif isinstance(message, CommandMsg):
            self._command(message)

    def _param_set(self, message: ParamSet) -> None:
        status, field = check_params(message.params)
        if self.force_param_status is not None:
            status, field = self.force_param_status, 0
        elif status == ParamStatus.OK and self.mode == Mode.ARMED:
            # What the firmware refuses to change mid-balance, the first in table order.
            frozen = next(
                (n for n in _ARMED_FROZEN if getattr(message.params, n) != getattr(self.params, n)),
                None,
            )
            if frozen is not None:
                status, field = ParamStatus.REFUSED_MODE, _FIELD_INDEX[frozen]
        if status == ParamStatus.OK:
            if not self._x_held():
                self.nudge_setpoint_m = 0.0  # the firmware's x starts at 0 where hold begins
            self.params = message.params
        if not self.ack_params:
            return
        self._send(
            ParamAck(message.request_id, int(status), field, self.params, params_hash(self.params))
        )
        code = EventCode.PARAMS_APPLIED if status == ParamStatus.OK else EventCode.PARAMS_REJECTED
        self._send(Event(int(code), int(EventLevel.INFO), field, 0.0, code.name.lower()))

    def _x_held(self) -> bool:
        """The firmware's ``x_held``: ARMED with the x terms driving the motors."""
        return self.mode == Mode.ARMED and position_hold(self.params) and not self.enc_fallback

    def _command_status(self, command: int, arg: float = 0.0) -> CommandStatus:
        """The firmware's answer to ``command`` (with ``arg``) in the current state."""
        if command == Command.PING:
            return CommandStatus.OK  # answered in every mode, as the firmware does
        if command not in tuple(Command):
            return CommandStatus.UNKNOWN_COMMAND
        if self.mode == Mode.FAULT and command != Command.DISARM:
            return CommandStatus.REFUSED_FAULT
        return self._mode_status(Command(command), arg)

    def _mode_status(self, command: Command, arg: float) -> CommandStatus:
        armed_refused = (Command.CALIBRATE, Command.SAVE_PARAMS, Command.REBOOT)
        if self.mode == Mode.ARMED and command in armed_refused:
            return CommandStatus.REFUSED_MODE
        if command == Command.ARM:
            return self._arm_status(arg)
        if command == Command.NUDGE:
            return check_nudge(arg) if self._x_held() else CommandStatus.REFUSED_MODE
        if command in (Command.MOTOR_TEST_LEFT, Command.MOTOR_TEST_RIGHT):
            if self.mode not in (Mode.READY, Mode.DISARMED):
                return CommandStatus.REFUSED_MODE
            return (
                CommandStatus.OK if abs(arg) <= MOTOR_TEST_DUTY_MAX else CommandStatus.INVALID_ARG
            )
        return CommandStatus.OK

    def _arm_status(self, arg: float) -> CommandStatus:
        if self.mode != Mode.READY:
            return CommandStatus.REFUSED_MODE
        if not self.params.wiring_confirmed and arg != ARM_ARG_UNCONFIRMED_WIRING:
            return CommandStatus.REFUSED_WIRING
        window = self.params.arm_window_deg
        if not -window <= self.tilt_deg <= window:
            return CommandStatus.REFUSED_TILT
        return CommandStatus.OK

    def _command(self, message: CommandMsg) -> None:
        command = message.command
        status = self._command_status(command, message.arg)
        if status == CommandStatus.OK:
            if command == Command.ARM:
                self.mode, self.enc_fallback, self.nudge_setpoint_m = Mode.ARMED, 0, 0.0
            elif command == Command.NUDGE:
                self.nudge_setpoint_m += message.arg
            elif command == Command.DISARM:
                self.mode, self.fault = Mode.DISARMED, Fault.NONE
            elif command == Command.CALIBRATE:
                self.mode = Mode.READY  # calibration is instant here
            elif command == Command.SAVE_PARAMS:
                self.param_source = ParamSource.EEPROM
        if self.ack_commands:
            self._send(CommandAck(message.request_id, command, int(status), int(self.mode)))
        if command == Command.PING and self.answer_ping_with_hello:
            self._send(self.hello())
        if command == Command.REBOOT and status == CommandStatus.OK:
            self.reboot(ResetCause.SOFTWARE)

    def set_fault(self, fault: Fault) -> None:
        """Latch a fault (mode FAULT) as the firmware would on a tilt beyond the cut-off."""
        with self._lock:
            self.fault = fault
            self.mode = Mode.FAULT

    def encoder_fallback(self, dead_wheels: int = 3) -> None:
        """Play the firmware's encoder fallback: EVENT ENCODER_FALLBACK, 2-state law until DISARM.

        ``dead_wheels``: 1 left, 2 right, 3 both (the event's ``arg``).
        """
        with self._lock:
            self.enc_fallback = dead_wheels
            self._send(
                Event(
                    int(EventCode.ENCODER_FALLBACK),
                    int(EventLevel.WARNING),
                    dead_wheels,
                    0.0,
                    "",
                )
            )

    def set_mode(self, mode: Mode) -> None:
        """Force a mode (a new mode ends an encoder fallback and the nudges, as in the firmware)."""
        with self._lock:
            self.mode = mode
            self.enc_fallback, self.nudge_setpoint_m = 0, 0.0

    def set_params(self, params: Params) -> None:
        """Change the robot's parameters behind the station's back (e.g. a reflash)."""
        with self._lock:
            self.params = params

    def replace(self, **changes: object) -> Params:
        """The robot's parameters with some fields changed (a helper for tests)."""
        return msgspec.structs.replace(self.params, **changes)


def _rewrite_body(frame: bytes, change: Callable[[bytearray], None], *, fix_crc: bool) -> bytes:
    """Decode a frame, change its body, re-encode it (with or without a valid CRC).

    The frame is ``COBS(body) | crc3 | 0x00``; without ``fix_crc`` the old crc3
    is kept, so it no longer matches the changed encoding.
    """
    body = bytearray(cobs_decode(frame[: -1 - CRC_SIZE]))
    change(body)
    if fix_crc:
        return seal(bytes(body))
    return cobs_encode(bytes(body)) + frame[-1 - CRC_SIZE :]


def _flip_payload_bit(frame: bytes) -> bytes:
    """The same frame with one payload bit flipped: intact framing, bad CRC."""

    def flip(body: bytearray) -> None:
        body[len(body) // 2] ^= 0x01

    return _rewrite_body(frame, flip, fix_crc=False)


def _with_version(frame: bytes, version: int) -> bytes:
    """The same frame with another protocol version byte and a valid CRC."""

    def set_version(body: bytearray) -> None:
        body[0] = version

    return _rewrite_body(frame, set_version, fix_crc=True)
