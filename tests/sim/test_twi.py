"""The patched simulator's TWI: datasheet status codes and bus time (harness self-test)."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest
import serial

from groundstation.sim import SimulatedRobot

from .conftest import imu_lines, read_lines

pytestmark = pytest.mark.sim

EXPECTED = ["08", "18", "28", "10", "40", *["50"] * 13, "58"]


def _selftest(harness: Path, elf: Path) -> dict[str, Any]:
    done = subprocess.run(
        [str(harness), "--selftest", str(elf)],
        check=False,
        capture_output=True,
        text=True,
        timeout=30,
    )
    records = [json.loads(x) for x in done.stdout.splitlines() if x.startswith("{")]
    (result,) = [r for r in records if r["type"] == "selftest"]
    assert done.returncode == (0 if result["ok"] else 1)
    return result


def test_selftest_sequence_and_time_at_400khz(harness: Path, probe_elf: Path) -> None:
    r = _selftest(harness, probe_elf)
    assert r["ok"] == 1
    assert str(r["codes"]).split() == EXPECTED
    assert r["twbr"] == 12
    # 17 bytes x 9 bits x 40 cycles = 6120 cycles of bus time; the probe
    # measured ~6879 (430 us) with firmware overhead on this platform.
    assert 6120 <= int(r["cycles"]) <= 7300
    assert 400.0 <= float(r["us"]) <= 460.0
    assert r["nacks"] == 0


def test_bus_time_scales_with_twbr(harness: Path, probe_elf: Path, probe100k_elf: Path) -> None:
    fast = _selftest(harness, probe_elf)
    slow = _selftest(harness, probe100k_elf)
    assert str(slow["codes"]).split() == EXPECTED
    # 100 kHz (TWBR = 72): 160 cycles per bit instead of 40.
    ratio = int(slow["cycles"]) / int(fast["cycles"])
    assert 3.3 < ratio < 4.0
    assert 1450.0 < float(slow["us"]) < 1700.0


def test_firmware_side_status_codes_polled_and_interrupt(probe_elf: Path) -> None:
    """What the firmware reads from TWSR, over the pty: polled and ISR-driven."""
    with SimulatedRobot(probe_elf, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        lines = read_lines(port, wall_s=5.0, until_t_s=0.6)
        port.close()
        report = robot.twi_report()
    polled = [x for x in lines if x.startswith("P ")]
    isr = [x for x in lines if x.startswith("I ")]
    who = [x for x in lines if x.startswith("W ")]
    assert polled
    assert isr
    assert who
    assert who[-1] == "W 68 err=0"
    for line in (polled[-1], isr[-1]):
        m = re.fullmatch(r"[PI] ((?:[0-9a-f]{2} )+)cyc=(\d+) err=(\d+)", line)
        assert m is not None, line
        assert m.group(1).split() == EXPECTED
        assert int(m.group(3)) == 0
        # from the START request to the STOP, measured by the firmware's Timer1
        assert 6120 <= int(m.group(2)) <= 8200
    assert report["expected"] == 1
    assert report["nacks"] == 0


def test_unplugged_imu_nacks(probe_elf: Path) -> None:
    with SimulatedRobot(probe_elf, fast=True) as robot:
        port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
        read_lines(port, wall_s=3.0, until_t_s=0.1)
        t_off = robot.request("imu off")["t"]
        lines = read_lines(port, wall_s=5.0, until_t_s=t_off + 0.3)
        port.close()
        report = robot.twi_report()
    samples = imu_lines(lines)
    after = [x for x in samples if x.t_s > t_off + 0.004]
    # every read after the unplug fails (the probe marks it " E"), none before
    assert len(after) > 100
    assert all(x.error for x in after)
    assert not any(x.error for x in samples if x.t_s < t_off - 0.004)
    assert report["nacks"] > 0
