"""Opening and listing serial ports: the only place that imports pyserial.

``open_port`` turns pyserial's ways of failing into one-line ``LinkError``s
(missing, busy, no permission) and switches on the driver's low-latency mode
where there is one (FTDI: the 16 ms latency timer becomes 1 ms; a pty has no
such mode and raises ``ValueError``, which is fine).
"""

from __future__ import annotations

import errno
import logging
import termios
from dataclasses import dataclass
from typing import Protocol, cast

import serial
from serial.tools import list_ports

from groundstation.errors import LinkError

__all__ = ["PORT_GONE_ERRORS", "PortInfo", "SerialPort", "list_serial_ports", "open_port"]

log = logging.getLogger(__name__)

#: What an unplugged port raises: ``read``/``write`` raise ``SerialException`` (an
#: ``OSError``), ``in_waiting`` a bare ``OSError`` (EIO), ``reset_input_buffer()``
#: a ``termios.error`` (not an ``OSError``). See LINK-NOTES.md.
PORT_GONE_ERRORS: tuple[type[BaseException], ...] = (
    serial.SerialException,
    OSError,
    termios.error,
)


class SerialPort(Protocol):
    """The part of ``serial.Serial`` the link uses."""

    @property
    def in_waiting(self) -> int:
        """Bytes buffered by the driver."""

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes; returns early on the timeout."""

    def write(self, data: bytes) -> int | None:
        """Write all of ``data``."""

    def cancel_read(self) -> None:
        """Wake a blocked ``read``."""

    def close(self) -> None:
        """Close the port."""


def _open_error(url: str, exc: serial.SerialException) -> LinkError:
    """One line that says why ``url`` cannot be opened."""
    code = getattr(exc, "errno", None)
    detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if code in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EBUSY) or "exclusively lock" in detail:
        return LinkError(f"port {url} is busy: another program has it open ({detail})")
    if code == errno.ENOENT:
        return LinkError(f"port {url} does not exist: is the robot plugged in? ({detail})")
    if code == errno.EACCES:
        return LinkError(f"port {url}: permission denied (join the 'dialout' group) ({detail})")
    return LinkError(f"port {url} cannot be opened: {detail}")


def open_port(url: str, *, baudrate: int, timeout_s: float) -> SerialPort:
    """Open ``url`` (a device path or a pyserial URL) for exclusive use.

    Parameters
    ----------
    url
        ``/dev/ttyUSB0``, ``/dev/ttyACM0``, a pty path, ``loop://``...
    baudrate
        Line rate (bit/s); a pty ignores it.
    timeout_s
        Read timeout (s): how long one ``read`` may block.

    Returns
    -------
    SerialPort
        The open port.

    Raises
    ------
    LinkError
        The port is missing, busy (another exclusive opener holds its flock), not
        permitted, or not a serial port.

    Notes
    -----
    Opening a real Arduino resets it through DTR (Linux raises DTR inside
    ``open()``, whatever ``dtr`` was set to): the caller waits for its boot HELLO.

    """
    try:
        port = serial.serial_for_url(url, baudrate=baudrate, exclusive=True, timeout=timeout_s)
    except serial.SerialException as exc:
        raise _open_error(url, exc) from None
    except (OSError, ValueError) as exc:
        raise LinkError(f"port {url} cannot be opened: {exc}") from None
    try:
        port.set_low_latency_mode(True)
    except (ValueError, NotImplementedError, AttributeError, OSError) as exc:
        # A pty, loop:// or a driver without ASYNC_LOW_LATENCY: nothing to tune.
        log.debug("no low-latency mode on %s: %s", url, exc)
    return cast("SerialPort", port)


@dataclass(frozen=True, slots=True)
class PortInfo:
    """One serial port the operating system lists.

    Attributes
    ----------
    device
        Path to open, e.g. ``/dev/ttyACM0``.
    description
        Human-readable name (USB product), ``n/a`` when unknown.
    vid, pid
        USB vendor and product id, ``None`` for non-USB ports.
    serial_number, manufacturer, location
        USB details, ``None`` when unknown.
    hwid
        pyserial's hardware id string.

    """

    device: str
    description: str
    vid: int | None
    pid: int | None
    serial_number: str | None
    manufacturer: str | None
    location: str | None
    hwid: str

    @property
    def usb_id(self) -> str | None:
        """``VID:PID`` in hex (``2341:0043`` is an Arduino Uno), ``None`` for non-USB ports."""
        if self.vid is None or self.pid is None:
            return None
        return f"{self.vid:04X}:{self.pid:04X}"


def list_serial_ports() -> list[PortInfo]:
    """The serial ports the OS knows (pyserial ``list_ports``), sorted by device.

    ptys and symlinks are never listed (pyserial only globs real tty drivers).
    """
    ports = [
        PortInfo(
            device=str(p.device),
            description=str(p.description),
            vid=p.vid,
            pid=p.pid,
            serial_number=p.serial_number,
            manufacturer=p.manufacturer,
            location=p.location,
            hwid=str(p.hwid),
        )
        for p in list_ports.comports()
    ]
    return sorted(ports, key=lambda p: p.device)
