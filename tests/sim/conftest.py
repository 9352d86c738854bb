"""Shared pieces of the simulated-robot tests: the harness, its test ELFs, a line reader."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import serial

from groundstation.sim import ensure_harness
from groundstation.sim._harness import TEST_ELF_DIR


@pytest.fixture(scope="session")
def harness() -> Path:
    return ensure_harness()


@pytest.fixture(scope="session")
def probe_elf(harness: Path) -> Path:
    return TEST_ELF_DIR / "twi_probe.elf"


@pytest.fixture(scope="session")
def probe100k_elf(harness: Path) -> Path:
    return TEST_ELF_DIR / "twi_probe_100k.elf"


@pytest.fixture(scope="session")
def flood_elf(harness: Path) -> Path:
    return TEST_ELF_DIR / "uart_flood.elf"


@dataclass(frozen=True)
class ImuLine:
    """One ``D`` line of the probe: raw MPU6050 counts at simulated time t_s."""

    t_s: float
    ax: int
    ay: int
    az: int
    temp: int
    gx: int
    gy: int
    gz: int
    error: bool = False

    @property
    def acc_angle_deg(self) -> float:
        return math.degrees(math.atan2(self.ax, self.az))


def read_lines(port: serial.Serial, *, wall_s: float, until_t_s: float | None = None) -> list[str]:
    """Text lines from the probe for ``wall_s`` seconds (or until a D line reaches until_t_s)."""
    buf = b""
    lines: list[str] = []
    deadline = time.monotonic() + wall_s
    while time.monotonic() < deadline:
        buf += port.read(65536)
        *done, buf = buf.split(b"\n")
        lines += [d.decode(errors="replace") for d in done]
        if until_t_s is not None:
            last = next((p for p in map(parse_imu, reversed(lines[-5:])) if p), None)
            if last is not None and last.t_s >= until_t_s:
                break
    return lines


def parse_imu(line: str) -> ImuLine | None:
    parts = line.split()
    error = parts[-1:] == ["E"]
    if error:
        parts = parts[:-1]
    if len(parts) != 9 or parts[0] != "D":
        return None
    try:
        v = [int(p) for p in parts[1:]]
    except ValueError:
        return None  # the cut first line of a late reader
    return ImuLine(v[0] / 1000.0, *v[1:], error=error)


def imu_lines(lines: list[str]) -> list[ImuLine]:
    out = [parse_imu(x) for x in lines]
    return [x for x in out if x is not None]
