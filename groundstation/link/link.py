"""The supervised serial link: reader thread, decoder, handshake, reconnect, writes.

One reader thread owns the port's input: it reads ``in_waiting or 1`` bytes
(never byte by byte: see LINK-NOTES.md), feeds ``protocol.codec.StreamDecoder``
and hands what it decoded to the consumer as :mod:`groundstation.link.items`
in arrival order. Writes come from any thread, serialised by a lock.

Supervision:

- Handshake: after every open, frames are withheld until a HELLO with the
  station's protocol version and spec hash arrives. An incompatible robot is
  a ``ProtocolError`` from :meth:`Link.open` (or a ``LinkProblem`` after a
  reconnect); its frames are never delivered.
- A vanished port (``SerialException``, ``OSError`` EIO, ``termios.error``)
  is closed and polled for every ``reconnect_poll_s`` until it opens again;
  then the handshake runs again and a ``LinkUp(reconnect=True)`` follows.
- A HELLO whose uptime went back, or a boot's first HELLO (seq 0) whose uptime
  did not grow, is a reboot (``RobotRebooted``, or the ``reboot_reason`` of the
  ``LinkUp`` after a reconnect).
- Opening a real Arduino resets it through DTR: ``hello_timeout_s`` covers
  the ~2 s bootloader plus one 1 s heartbeat.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from groundstation.errors import LinkError
from groundstation.link.handshake import check_hello, reboot_reason
from groundstation.link.items import (
    FramesReceived,
    LinkDown,
    LinkItem,
    LinkProblem,
    LinkUp,
    RobotRebooted,
)
from groundstation.link.port import PORT_GONE_ERRORS, SerialPort, open_port
from groundstation.link.stats import DecoderCounts, LinkMeter, LinkState, LinkStats
from protocol import codec
from protocol.errors import ProtocolError, VersionError
from protocol.messages import CommandMsg, Hello, Message, Telemetry
from protocol.spec import PROTOCOL_VERSION, Command

__all__ = ["Link", "LinkConfig"]

log = logging.getLogger(__name__)

_SYNC_MAX_BYTES = 4096  # bytes kept while looking for the first delimiter after an open
#: Request id of the link's own PING (sessions number their requests from 1).
_SOLICIT_REQUEST_ID = 0


def _is_pty(url: str) -> bool:
    """``url`` is (a symlink to) a pseudo-terminal slave."""
    return os.path.realpath(url).startswith("/dev/pts/")


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How to open and supervise the port.

    Attributes
    ----------
    url
        Device path, pty path or pyserial URL. Prefer ``/dev/serial/by-id/...``
        for a USB adapter: that symlink names the same adapter after a replug,
        whereas ``/dev/ttyACM0`` may come back as ``/dev/ttyACM1``.
    baudrate
        Line rate (bit/s).
    read_timeout_s
        Longest single blocking read (s): bounds how late stop/timeouts are seen.
    hello_timeout_s
        How long to wait for the first HELLO after an open (s): DTR reset + bootloader
        (~2 s) + one heartbeat period (1 s).
    reconnect
        Poll for a vanished port and reconnect; when False, a lost port ends the link.
    reconnect_poll_s
        Interval between attempts to reopen a vanished port (s).
    silence_timeout_s
        A connected robot that sent nothing for this long is reported (s).

    """

    url: str
    baudrate: int = 1_000_000
    read_timeout_s: float = 0.05
    hello_timeout_s: float = 3.5
    reconnect: bool = True
    reconnect_poll_s: float = 0.01
    silence_timeout_s: float = 2.5


class Link:
    """A supervised serial connection to the robot.

    Parameters
    ----------
    config
        Port and supervision settings (a bare URL uses the defaults).
    sink
        Called from the reader thread with every :data:`~groundstation.link.items.LinkItem`;
        must not block. Without one, items queue up for :meth:`get`.

    Examples
    --------
    >>> link = Link("/dev/ttyACM0")  # doctest: +SKIP
    >>> hello = link.open()  # waits for the robot's HELLO  # doctest: +SKIP

    """

    def __init__(
        self, config: LinkConfig | str, *, sink: Callable[[LinkItem], None] | None = None
    ) -> None:
        self._config = LinkConfig(config) if isinstance(config, str) else config
        self._queue: queue.SimpleQueue[LinkItem] = queue.SimpleQueue()
        self._sink: Callable[[LinkItem], None] = sink if sink is not None else self._queue.put
        self._meter = LinkMeter(self._config.url)
        self._write_lock = threading.Lock()
        self._port: SerialPort | None = None
        self._state: LinkState = "closed"
        self._hello: Hello | None = None
        self._hello_mono_ns = 0  # when it was received
        self._tx_seq = 0
        self._decoder = codec.StreamDecoder()
        self._syncing = True
        self._sync_buf = b""
        self._handshake_deadline_ns = 0
        self._handshake_reported = ""
        self._last_rx_mono_ns = 0
        self._silence_reported = False
        self._connected_once = False
        self._next_open_ns = 0
        self._first_done = threading.Event()
        self._first_error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- public --------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The port this link opens."""
        return self._config.url

    @property
    def config(self) -> LinkConfig:
        """The settings."""
        return self._config

    @property
    def state(self) -> LinkState:
        """``closed``, ``connecting``, ``handshake``, ``connected`` or ``reconnecting``."""
        return self._state

    @property
    def connected(self) -> bool:
        """The port is open and the robot passed the handshake."""
        return self._state == "connected"

    @property
    def hello(self) -> Hello | None:
        """The last HELLO accepted from the robot."""
        return self._hello

    def open(self) -> Hello:
        """Open the port, start the reader and wait for the robot's HELLO.

        Returns
        -------
        Hello
            The robot's first accepted HELLO.

        Raises
        ------
        LinkError
            The port is missing or busy, or no HELLO came within ``hello_timeout_s``.
        ProtocolError
            The robot speaks another protocol version or spec (nothing is delivered).

        """
        if self._thread is not None:
            raise LinkError(f"link to {self.url} is already open")
        # A closed link may be opened again: it starts over (a first connect).
        self._first_done.clear()
        self._first_error = None
        self._connected_once = False
        self._hello = None
        self._set_state("connecting")
        try:
            port = open_port(
                self.url,
                baudrate=self._config.baudrate,
                timeout_s=self._config.read_timeout_s,
            )
        except LinkError:
            self._set_state("closed")
            raise
        self._attach(port)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"link:{self.url}", daemon=True)
        self._thread.start()
        self._first_done.wait(self._config.hello_timeout_s + 5.0)
        error = self._first_error
        if error is None and self._hello is None:
            error = LinkError(f"no answer from the link reader on {self.url}")
        if error is not None:
            self.close()
            raise error
        assert self._hello is not None
        return self._hello

    def close(self) -> None:
        """Stop the reader and close the port (idempotent)."""
        self._stop.set()
        port = self._port
        if port is not None:
            with contextlib.suppress(*PORT_GONE_ERRORS):
                port.cancel_read()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._thread = None
        self._detach()
        self._set_state("closed")

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, message: Message) -> int:
        """Encode ``message`` with the next sequence number and write it.

        Returns
        -------
        int
            The sequence number used.

        Raises
        ------
        LinkError
            Not connected (no port, or the handshake has not passed), or the write failed.

        """
        with self._write_lock:
            port = self._port
            if port is None or self._state != "connected":
                raise LinkError(f"not connected to the robot on {self.url} ({self._state})")
            seq = self._tx_seq
            frame = codec.encode(message, seq)
            try:
                port.write(frame)
            except PORT_GONE_ERRORS as exc:
                raise LinkError(f"write to {self.url} failed: {exc}") from None
            self._tx_seq = (seq + 1) & 0xFFFF
            return seq

    def get(self, timeout_s: float | None = None) -> LinkItem | None:
        """The next item (only without a ``sink``); ``None`` after ``timeout_s``."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def stats(self) -> LinkStats:
        """Statistics now (refits the clock: call it about once a second)."""
        return self._meter.snapshot()

    # -- reader thread -------------------------------------------------------------
    def _set_state(self, state: LinkState) -> None:
        self._state = state
        self._meter.set_state(state)

    def _attach(self, port: SerialPort) -> None:
        """A freshly opened port: new decoder, resynchronise, handshake."""
        self._meter.retire_decoder()
        self._decoder = codec.StreamDecoder()
        self._meter.restart_sequence()
        self._syncing = True
        self._sync_buf = b""
        self._handshake_deadline_ns = time.monotonic_ns() + int(self._config.hello_timeout_s * 1e9)
        self._handshake_reported = ""
        with self._write_lock:
            self._port = port
        self._set_state("handshake")
        if _is_pty(self.url):
            self._solicit_hello(port)

    def _solicit_hello(self, port: SerialPort) -> None:
        """Ask for a HELLO now instead of waiting up to a heartbeat period (1 s).

        Only on a pty (the simulated robot, the pty robot): the firmware answers PING
        in every mode, and a peer that also sends a HELLO then makes a reconnect take
        milliseconds. Never on a real port: opening an Arduino resets it through DTR,
        its boot HELLO comes by itself, and bytes sent into its bootloader make it
        leave through a watchdog reset (the firmware would then report that cause).
        """
        frame = codec.encode(CommandMsg(_SOLICIT_REQUEST_ID, int(Command.PING), 0.0), self._tx_seq)
        with self._write_lock:
            try:
                port.write(frame)
            except PORT_GONE_ERRORS as exc:
                log.debug("PING on %s failed: %s", self.url, exc)
                return
            self._tx_seq = (self._tx_seq + 1) & 0xFFFF

    def _detach(self) -> None:
        with self._write_lock:
            port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except PORT_GONE_ERRORS as exc:
                log.debug("closing %s: %s", self.url, exc)

    def _fail_first(self, error: BaseException) -> None:
        """The initial handshake failed: :meth:`open` raises ``error``."""
        self._first_error = error
        self._stop.set()
        self._first_done.set()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                port = self._port
                if port is None:
                    if not self._reopen():
                        time.sleep(self._config.reconnect_poll_s)
                    continue
                try:
                    data = port.read(port.in_waiting or 1)
                except PORT_GONE_ERRORS as exc:
                    self._lost(str(exc) or type(exc).__name__)
                    continue
                mono_ns = time.monotonic_ns()
                if data:
                    self._on_bytes(data, time.time_ns(), mono_ns)
                self._check_timeouts(mono_ns)
        except Exception as exc:  # the reader must never die silently
            log.exception("link reader on %s failed", self.url)
            if not self._connected_once:
                self._fail_first(LinkError(f"link reader on {self.url} failed: {exc}"))
            else:
                self._sink(LinkDown(time.time_ns(), f"link reader failed: {exc}"))
        finally:
            self._first_done.set()

    def _lost(self, reason: str) -> None:
        """The port vanished: close it, tell the consumer, poll for its return."""
        was = self._state
        self._detach()
        if not self._connected_once:
            self._fail_first(LinkError(f"port {self.url} vanished during the handshake: {reason}"))
            return
        log.info("port %s lost: %s", self.url, reason)
        if self._config.reconnect:
            self._set_state("reconnecting")
        else:
            self._set_state("closed")
            self._stop.set()
        if was in ("connected", "handshake"):
            self._sink(LinkDown(time.time_ns(), f"port {self.url} lost: {reason}"))

    def _reopen(self) -> bool:
        """Try to reopen a vanished port once; True when it is open again."""
        now_ns = time.monotonic_ns()
        if now_ns < self._next_open_ns:
            return False
        self._next_open_ns = now_ns + int(self._config.reconnect_poll_s * 1e9)
        try:
            port = open_port(
                self.url,
                baudrate=self._config.baudrate,
                timeout_s=self._config.read_timeout_s,
            )
        except LinkError:
            return False
        log.info("port %s is back", self.url)
        self._attach(port)
        return True

    def _check_timeouts(self, mono_ns: int) -> None:
        if self._state == "handshake" and mono_ns > self._handshake_deadline_ns:
            text = (
                f"no HELLO from the robot on {self.url} within "
                f"{self._config.hello_timeout_s:.1f} s{self._garbage_hint()}"
            )
            if not self._connected_once:
                self._fail_first(LinkError(text))
                return
            if text != self._handshake_reported:
                self._handshake_reported = text
                self._sink(LinkProblem(time.time_ns(), text))
            self._handshake_deadline_ns = mono_ns + int(self._config.hello_timeout_s * 1e9)
        elif self._state == "connected":
            silent_s = (mono_ns - self._last_rx_mono_ns) * 1e-9
            if silent_s > self._config.silence_timeout_s and not self._silence_reported:
                self._silence_reported = True
                self._sink(
                    LinkProblem(time.time_ns(), f"robot on {self.url} silent for {silent_s:.1f} s")
                )

    def _garbage_hint(self) -> str:
        counts = self._decoder.stats
        if counts.crc_errors or counts.framing_errors:
            return (
                f" ({counts.crc_errors} CRC and {counts.framing_errors} framing errors: "
                "wrong baud rate, a firmware built for another protocol version, "
                "or not a robot?)"
            )
        if counts.frames:
            return f" ({counts.frames} frames but no HELLO)"
        return " (no bytes: is the robot powered?)" if counts.bytes == 0 else ""

    def _decode(self, data: bytes) -> list[codec.Received]:
        """Feed the decoder, leniently for the first bytes after an open.

        Right after an open, the bytes before the first delimiter may be the tail of a
        frame sent before we listened: they are decoded apart, so that they do not count
        as errors (a complete frame among them is still kept).
        """
        if not self._syncing:
            return self._decoder.feed(data)
        buf = self._sync_buf + data
        cut = buf.find(b"\x00")
        if cut < 0:
            self._sync_buf = buf[-_SYNC_MAX_BYTES:]
            return []
        self._syncing = False
        self._sync_buf = b""
        head = codec.StreamDecoder().feed(buf[: cut + 1])
        return head + self._decoder.feed(buf[cut + 1 :])

    def _on_bytes(self, data: bytes, t_ns: int, mono_ns: int) -> None:
        meter = self._meter
        meter.on_bytes(len(data), mono_ns)
        frames = self._decode(data)
        counts = self._decoder.stats
        meter.set_decoder_counts(
            DecoderCounts(
                counts.crc_errors,
                counts.framing_errors,
                counts.version_errors,
                counts.unknown_ids,
            )
        )
        if self._state == "handshake" and counts.version_errors:
            self._foreign_version(data)
            return
        if not frames:
            return
        self._last_rx_mono_ns = mono_ns
        self._silence_reported = False
        deliver: list[codec.Received] = []
        for received in frames:
            message = received.message
            if isinstance(message, Hello) and not self._on_hello(
                message, received.seq, t_ns, deliver
            ):
                if self._stop.is_set():
                    return
                continue
            meter.on_frame(received.seq, mono_ns)
            if isinstance(message, Telemetry):
                meter.on_robot_time(message.t_us, mono_ns)
            if self._state == "connected":
                deliver.append(received)
        if deliver:
            self._sink(FramesReceived(t_ns, deliver))

    def _flush(self, t_ns: int, deliver: list[codec.Received]) -> None:
        """Hand over the frames so far, so an item that follows keeps its place."""
        if deliver:
            self._sink(FramesReceived(t_ns, list(deliver)))
            deliver.clear()

    def _on_hello(self, hello: Hello, seq: int, t_ns: int, deliver: list[codec.Received]) -> bool:
        """Handshake and reboot checks; False when the HELLO is refused."""
        try:
            check_hello(hello, self.url)
        except ProtocolError as exc:
            if not self._connected_once:
                self._fail_first(exc)
                return False
            self._flush(t_ns, deliver)
            if self._state == "connected":
                self._set_state("handshake")
            if str(exc) != self._handshake_reported:
                self._handshake_reported = str(exc)
                self._sink(LinkProblem(t_ns, str(exc)))
            return False
        previous = self._hello
        now_ns = time.monotonic_ns()
        reason = None
        if previous is not None:
            # Across a reconnect, the time that passed also counts (see reboot_reason).
            elapsed_ms = (
                (now_ns - self._hello_mono_ns) * 1e-6 if self._state == "handshake" else None
            )
            reason = reboot_reason(previous, hello, elapsed_ms=elapsed_ms, seq=seq)
        if reason is not None:
            self._meter.on_reboot()
        self._hello = hello
        self._hello_mono_ns = now_ns
        if self._state == "handshake":
            self._flush(t_ns, deliver)
            reconnect = self._connected_once
            if reconnect:
                self._meter.on_reconnect()
            self._connected_once = True
            self._set_state("connected")
            self._sink(LinkUp(t_ns, hello, reconnect=reconnect, reboot_reason=reason))
            self._first_done.set()
        elif reason is not None and previous is not None:
            self._flush(t_ns, deliver)
            self._sink(RobotRebooted(t_ns, hello, previous, reason))
        return True

    def _foreign_version(self, data: bytes) -> None:
        """Frames with another protocol version during the handshake: refuse the robot."""
        got = "another"
        for chunk in data.split(b"\x00"):
            try:
                codec.decode(chunk)
            except VersionError as exc:
                got = str(exc.got)
                break
            except ProtocolError:
                continue
        error = ProtocolError(
            f"robot on {self.url} sends protocol version {got} frames, "
            f"this station speaks {PROTOCOL_VERSION}: flash matching firmware"
        )
        if not self._connected_once:
            self._fail_first(error)
        elif str(error) != self._handshake_reported:
            self._handshake_reported = str(error)
            self._sink(LinkProblem(time.time_ns(), str(error)))
