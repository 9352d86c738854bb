"""The harness's pty bridge: lossless under a saturated 1 Mbaud line, back-pressure, echo."""

from __future__ import annotations

import os
import random
import re
import time
from pathlib import Path

import pytest
import serial

from groundstation.sim import SimulatedRobot

pytestmark = pytest.mark.sim

FRAME = re.compile(rb"F([0-9a-f]{8})([a-p]{28})")
FRAME_BYTES = 38


def _check_frames(data: bytes) -> int:
    """Every frame after the first newline is whole and numbered one after the other."""
    body = data[data.index(b"\n") + 1 :]
    body = body[: body.rindex(b"\n") + 1]
    lines = body.split(b"\n")[:-1]
    assert lines, "no whole frame"
    first = None
    for k, line in enumerate(lines):
        m = FRAME.fullmatch(line)
        assert m is not None, f"frame {k} damaged: {line[:50]!r}"
        n = int(m.group(1), 16)
        if first is None:
            first = n
        assert n == first + k, f"frame {k}: counter {n}, expected {first + k} (lost frames)"
        assert m.group(2) == bytes([ord("a") + (n & 15)]) * 28
    return len(lines)


def _read_for(
    port: serial.Serial, wall_s: float, *, pause_s: float = 0.0, size: int = 65536
) -> bytes:
    chunks = []
    deadline = time.monotonic() + wall_s
    while time.monotonic() < deadline:
        chunks.append(port.read(size))
        if pause_s:
            time.sleep(pause_s)
    return b"".join(chunks)


def test_saturated_line_loses_nothing(flood_elf: Path) -> None:
    with SimulatedRobot(flood_elf, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        t0 = robot.status()["t"]
        data = _read_for(port, 2.0)
        st = robot.status()
        port.close()
    frames = _check_frames(data)
    sim_s = st["t"] - t0
    # The line is saturated: ~1e6 / 10 bits = 100 kB/s of simulated time.
    rate = len(data) / sim_s
    assert rate > 90_000, f"{rate:.0f} B/s"
    assert frames > 0.9 * sim_s * 100_000 / FRAME_BYTES
    assert st["overflows"] == 0


def test_slow_reader_stalls_the_simulation_instead_of_losing(flood_elf: Path) -> None:
    with SimulatedRobot(flood_elf, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.02)
        # 1 KiB every ~100 ms (~10 kB/s of wall time, far slower than the line)
        # until the harness has stalled, however fast this machine runs it
        chunks = []
        deadline = time.monotonic() + 30.0
        while robot.status()["stalls"] == 0 and time.monotonic() < deadline:
            chunks.append(port.read(1024))
            time.sleep(0.1)
        chunks.append(_read_for(port, 1.0, pause_s=0.1, size=1024))
        st = robot.status()
        port.close()
    data = b"".join(chunks)
    frames = _check_frames(data)
    assert frames > 20
    assert st["stalls"] > 0
    assert st["stall_s"] > 0.1
    assert st["overflows"] == 0


def test_no_reader_drops_then_a_late_reader_gets_whole_frames(flood_elf: Path) -> None:
    with SimulatedRobot(flood_elf, fast=True) as robot:
        time.sleep(0.3)
        before = robot.status()
        assert before["pty_attached"] == 0
        assert before["bytes_dropped"] > 10_000  # an unplugged cable
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        data = _read_for(port, 1.0)
        port.close()
    assert _check_frames(data) > 500


def test_bytes_to_the_robot_arrive_in_order(flood_elf: Path) -> None:
    """The flood ELF echoes every byte once it has received one.

    Sent in 500-byte bursts (a station sends short command frames): simavr's
    UART has no transmit double buffer, so an echo at the full line rate
    falls behind by a byte whenever the UDRE interrupt misses a slot.
    """
    rng = random.Random(7)
    payload = bytes(rng.randrange(256) for _ in range(20_000))
    with SimulatedRobot(flood_elf, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05, write_timeout=10)
        port.write(b"\x00")  # switch to echo
        time.sleep(0.3)
        while port.read(65536):  # the flood before the switch, then the echoed 0x00
            pass
        got = b""
        deadline = time.monotonic() + 20.0
        for k in range(0, len(payload), 500):
            port.write(payload[k : k + 500])
            while len(got) < k + 500 and time.monotonic() < deadline:
                got += port.read(65536)
        st = robot.status()
        port.close()
    assert got == payload
    assert st["bytes_in"] >= len(payload) + 1


def test_port_path_is_a_tty_for_pyserial(flood_elf: Path) -> None:
    with SimulatedRobot(flood_elf, fast=True) as robot:
        assert os.path.islink(robot.port)
        assert os.path.realpath(robot.port) == robot.pty_path
        fd = os.open(robot.port, os.O_RDWR | os.O_NOCTTY)
        try:
            assert os.isatty(fd)
        finally:
            os.close(fd)
