"""Flash the robot firmware onto a real robot through its Arduino bootloader.

Owns the ``groundstation flash`` command's work: build ``firmware/build/robot.hex``
when needed (``make -C firmware``), check the tools and the port, and run
avrdude with the Arduino Uno's bootloader settings
(``-c arduino -p m328p -b 115200``). Every failure is one
:class:`FlashError` (or :class:`~groundstation.errors.LinkError` for a missing
port) with a one-line message.
"""

from __future__ import annotations

import logging
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from groundstation.errors import GroundstationError, LinkError

__all__ = ["FIRMWARE_DIR", "FlashError", "FlashResult", "build_firmware", "flash"]

_log = logging.getLogger(__name__)

FIRMWARE_DIR = Path(__file__).resolve().parents[1] / "firmware"
"""The firmware tree (``make -C`` target)."""

BOOTLOADER_BAUD = 115_200
"""Optiboot on the Arduino Uno talks at 115200 baud (not the firmware's 1 Mbaud)."""


class FlashError(GroundstationError, RuntimeError):
    """The firmware could not be built or written to the robot."""


@dataclass(frozen=True)
class FlashResult:
    """What was written where.

    Attributes
    ----------
    port : str
        The serial port of the robot's bootloader.
    hex_path : Path
        The Intel HEX image avrdude wrote.
    image_bytes : int
        Bytes of program data in the image.

    """

    port: str
    hex_path: Path
    image_bytes: int


def _last_error_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for line in reversed(lines):
        if "error" in line.lower():
            return line
    return lines[-1] if lines else "no output"


def build_firmware(firmware_dir: Path = FIRMWARE_DIR) -> Path:
    """Build the AVR image if it is out of date and return the path of ``robot.hex``.

    Raises
    ------
    FlashError
        When ``make`` is missing or the build fails (the last error line is shown).

    """
    make = shutil.which("make")
    if make is None:
        raise FlashError("make not found: install make and gcc-avr/avr-libc to build the firmware")
    _log.info("building the firmware in %s", firmware_dir)
    result = subprocess.run(
        [make, "-s", "-C", str(firmware_dir), "all"],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        reason = _last_error_line(result.stderr or result.stdout)
        raise FlashError(f"firmware build failed: {reason}")
    hex_path = firmware_dir / "build" / "robot.hex"
    if not hex_path.is_file():
        raise FlashError(f"firmware build produced no {hex_path}")
    return hex_path


def _image_bytes(hex_path: Path) -> int:
    """Count the data bytes of an Intel HEX file (record type 00)."""
    total = 0
    for line in hex_path.read_text(encoding="ascii").splitlines():
        if line.startswith(":") and len(line) >= 11 and line[7:9] == "00":
            total += int(line[1:3], 16)
    return total


def flash(
    port: str,
    *,
    hex_path: Path | None = None,
    avrdude: str = "avrdude",
    baud: int = BOOTLOADER_BAUD,
) -> FlashResult:
    """Write the firmware to the robot on ``port`` with avrdude.

    Parameters
    ----------
    port : str
        Serial port of the robot (e.g. ``/dev/ttyACM0``); the bootloader runs
        after the reset avrdude triggers through DTR.
    hex_path : Path, optional
        Image to write; by default ``firmware/build/robot.hex``, built first
        when out of date.
    avrdude : str
        The avrdude executable (name on PATH or a path).
    baud : int
        Bootloader baud rate.

    Returns
    -------
    FlashResult

    Raises
    ------
    FlashError
        avrdude missing, the build failed, or avrdude failed (its last error line).
    LinkError
        The port does not exist.

    """
    avrdude_path = shutil.which(avrdude)
    if avrdude_path is None:
        raise FlashError(f"{avrdude} not found: install avrdude (apt-get install avrdude)")
    # A device path must exist; names like COM3 are left to avrdude.
    if "/" in port and not Path(port).exists():
        raise LinkError(f"serial port {port} not found: is the robot plugged in? (try 'ports')")
    if hex_path is None:
        hex_path = build_firmware()
    elif not hex_path.is_file():
        raise FlashError(f"image {hex_path} not found")
    cmd = [
        avrdude_path,
        "-c",
        "arduino",
        "-p",
        "m328p",
        "-P",
        port,
        "-b",
        str(baud),
        "-D",  # optiboot erases page by page itself
        "-U",
        f"flash:w:{hex_path}:i",
    ]
    _log.info("flashing %s: %s", port, " ".join(cmd))
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise FlashError(f"avrdude failed on {port}: {_last_error_line(result.stderr)}")
    return FlashResult(port=port, hex_path=hex_path, image_bytes=_image_bytes(hex_path))
