"""The Python launcher: start-up errors are one line, close() never hangs, truth as SimTruth."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import pytest
import serial

from groundstation.errors import SimError
from groundstation.listener import SimTruth
from groundstation.sim import SimConfig, SimulatedRobot

pytestmark = pytest.mark.sim


def test_missing_elf_is_a_one_line_sim_error(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="firmware ELF not found") as info:
        SimulatedRobot(tmp_path / "nope.elf")
    assert "\n" not in str(info.value)


def test_an_elf_that_is_not_one_is_reported(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.elf"
    bogus.write_text("not an ELF\n")
    with pytest.raises(SimError, match="exited at start-up") as info:
        SimulatedRobot(bogus)
    assert "cannot read firmware ELF" in str(info.value)
    assert "\n" not in str(info.value)


def test_close_never_hangs_with_a_stalled_reader(flood_elf: Path) -> None:
    robot = SimulatedRobot(flood_elf, fast=True)
    port = serial.Serial(robot.port, 1_000_000, timeout=0.05)
    # never read: the kernel's pty buffer and the ring fill, the simulation stalls
    deadline = time.monotonic() + 10.0
    while robot.status()["stalls"] == 0 and time.monotonic() < deadline:
        time.sleep(0.1)
    stalled = robot.status()
    assert stalled["stalls"] >= 1
    time.sleep(0.2)
    # answers come while stalled, and simulated time stands still
    assert robot.status()["t"] == pytest.approx(stalled["t"], abs=0.002)
    pid = robot._proc.pid
    t0 = time.monotonic()
    robot.close()
    assert time.monotonic() - t0 < 4.0
    assert not robot.running
    robot.close()  # twice is fine
    port.close()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert robot.exit_record is not None
    assert robot.exit_record["overflows"] == 0


def test_close_after_the_harness_died(probe_elf: Path) -> None:
    robot = SimulatedRobot(probe_elf, fast=True)
    os.kill(robot._proc.pid, signal.SIGKILL)
    robot._proc.wait(timeout=5)
    with pytest.raises(SimError):
        robot.status()
    t0 = time.monotonic()
    robot.close()
    assert time.monotonic() - t0 < 4.0


def test_context_manager_stops_on_error(probe_elf: Path) -> None:
    with pytest.raises(RuntimeError), SimulatedRobot(probe_elf, fast=True) as robot:
        proc = robot._proc
        raise RuntimeError("boom")
    assert proc.poll() is not None
    assert not Path(robot.port).exists()


def test_truth_is_simtruth_in_degrees(probe_elf: Path) -> None:
    cfg = SimConfig(tilt_deg=3.0)
    seen: list[SimTruth] = []
    with SimulatedRobot(probe_elf, config=cfg, fast=True) as robot:
        first = next(robot.truth(200.0, timeout_s=5.0))
        robot.on_truth(seen.append, rate_hz=200.0)
        time.sleep(0.3)
        robot.set_tilt(-2.0)
        # Records queued before the tilt changed are still in the stream (a fast run
        # covers seconds of simulated time in the 0.3 s above): wait past the change.
        tilted_at_s = robot.status()["t"]
        later = next(s for s in robot.truth(200.0, timeout_s=5.0) if s.t_sim_s > tilted_at_s)
        robot.reset()
        st = robot.status()
    assert isinstance(first, SimTruth)
    assert first.phi_deg == pytest.approx(3.0)
    assert later.phi_deg == pytest.approx(-2.0)
    assert seen
    assert all(isinstance(s, SimTruth) for s in seen)
    assert st["held"] == 1
    assert math.isfinite(st["realtime_factor"])


def test_real_time_pacing_follows_the_wall_clock(probe_elf: Path) -> None:
    with SimulatedRobot(probe_elf) as robot:
        a = robot.status()
        time.sleep(1.0)
        b = robot.status()
    sim_s = b["t"] - a["t"]
    wall_s = b["wall_s"] - a["wall_s"]
    # never ahead of the wall clock; behind only when the machine is loaded
    # (the harness needs ~40 % of a core in real time: bench/firmware_cycles.py)
    assert sim_s <= wall_s * 1.02 + 0.005
    assert sim_s > 0.3 * wall_s


def _alive(pid: int) -> bool:
    """Running, not merely a zombie nobody has reaped yet."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def test_the_harness_exits_when_its_station_is_killed(probe_elf: Path) -> None:
    """kill -9 of the station must not leave a simulator burning a core forever."""
    import subprocess
    import sys

    code = (
        "import sys, time\n"
        "from pathlib import Path\n"
        "from groundstation.sim import SimulatedRobot\n"
        "robot = SimulatedRobot(Path(sys.argv[1]))\n"
        "print(robot.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    with subprocess.Popen(
        [sys.executable, "-c", code, str(probe_elf)], stdout=subprocess.PIPE, text=True
    ) as station:
        assert station.stdout is not None
        harness = int(station.stdout.readline())
        try:
            assert _alive(harness)
            station.kill()
            station.wait(10)
            deadline = time.monotonic() + 5.0
            while _alive(harness) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert not _alive(harness), "the orphaned harness kept running"
        finally:
            if _alive(harness):
                os.kill(harness, signal.SIGKILL)
