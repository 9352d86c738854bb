"""The station as a process (``groundstation ui --serial PORT --record DIR``) against a pty robot.

- kill -9 while recording: the salvaged file holds every frame up to at most
  the last second before the kill, with no hole.
- SIGTERM and Ctrl-C (SIGINT): the file is finished (no ``.part``), with no hole,
  up to the stop.
- A second station on the same port: exit 1 with one line saying the port is busy.
- A robot with another protocol version or spec hash: exit 1 with one line, and
  through the API a ``ProtocolError`` with nothing delivered to any listener.

The pty robot stamps TELEMETRY ``t_us`` with its uptime on this host's monotonic
clock, so each recorded frame says when it was sent.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundstation.errors import LinkError
from groundstation.link.pty_robot import PtyRobot
from groundstation.record import open_recording, salvage
from groundstation.session import Session
from protocol.errors import ProtocolError
from protocol.spec import PROTOCOL_VERSION, SPEC_HASH

from .helpers import ROOT, Keeper, seq_runs

STATION = ROOT / ".venv" / "bin" / "groundstation"


@pytest.fixture
def robot(tmp_path: Path) -> Iterator[PtyRobot]:
    peer = PtyRobot(tmp_path / "ttyROBOT", telemetry_hz=500.0)
    peer.start()
    try:
        yield peer
    finally:
        peer.stop()


def start_station(port: Path, record_dir: Path | None = None) -> subprocess.Popen[str]:
    args = [str(STATION), "ui", "--serial", str(port), "--http-port", "0"]
    if record_dir is not None:
        args += ["--record", str(record_dir)]
    return subprocess.Popen(
        args,
        cwd=port.parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def wait_live(proc: subprocess.Popen[str], timeout_s: float = 60.0) -> str:
    assert proc.stderr is not None
    deadline = time.monotonic() + timeout_s
    lines = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if " live on " in line:
            return line
    proc.kill()
    raise AssertionError(f"station did not come up: {''.join(lines)}")


def robot_time_s(robot: PtyRobot) -> float:
    return robot.uptime_ms() / 1000.0


def recorded_telemetry(path: Path) -> list[tuple[int, float]]:
    """(seq, t_us in s) of every /telemetry message."""
    with open_recording(path) as rec:
        return [(m.data["seq"], m.data["t_mcu_us"] * 1e-6) for m in rec.messages(["/telemetry"])]


def assert_no_hole(tel: list[tuple[int, float]], robot: PtyRobot, write_failures: int) -> None:
    """Seqs contiguous, except what the robot itself could not write (a full pty buffer)."""
    # TELEMETRY shares the seq counter with the 1 s HELLO: a hole of one is a HELLO.
    runs = seq_runs([s for s, _ in tel])
    missing = 0
    for (first, n), nxt in itertools.pairwise(runs):
        hole = (nxt[0] - (first + n)) & 0xFFFF
        if hole > 1:
            missing += hole
    dropped_by_robot = robot.write_failures - write_failures
    assert missing <= dropped_by_robot, (
        f"{missing} frames missing in the recording, the robot dropped {dropped_by_robot}: "
        f"runs {runs[:10]}"
    )


def stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)
    if proc.stderr is not None:
        proc.stderr.close()


def test_kill_9_while_recording_loses_at_most_the_last_second(
    robot: PtyRobot, tmp_path: Path
) -> None:
    record_dir = tmp_path / "rec"
    proc = start_station(robot.port_path, record_dir)
    failures = robot.write_failures
    try:
        wait_live(proc)
        time.sleep(3.0)
        t_kill = robot_time_s(robot)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        stop(proc)
    parts = list(record_dir.glob("*.mcap.part"))
    assert len(parts) == 1, list(record_dir.iterdir())
    report = salvage(parts[0])
    assert report.output is not None
    out = report.output
    tel = recorded_telemetry(out)
    assert len(tel) > 500
    assert_no_hole(tel, robot, failures)
    lost_s = t_kill - tel[-1][1]
    assert lost_s <= 1.0, f"the salvaged file ends {lost_s:.2f} s before the kill"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_lose_nothing(robot: PtyRobot, tmp_path: Path, sig: int) -> None:
    record_dir = tmp_path / "rec"
    proc = start_station(robot.port_path, record_dir)
    failures = robot.write_failures
    try:
        wait_live(proc)
        time.sleep(2.0)
        t_stop = robot_time_s(robot)
        proc.send_signal(sig)
        assert proc.wait(20) == 0
    finally:
        stop(proc)
    assert not list(record_dir.glob("*.part"))
    files = list(record_dir.glob("*.mcap"))
    assert len(files) == 1
    with open_recording(files[0]) as rec:
        assert rec.complete
        assert not rec.notes
        # Every message the recorder accepted is in the file.
        assert rec.message_count == int(rec.session_end["messages"])
        assert rec.session_end["ended_by"] == "close"
    tel = recorded_telemetry(files[0])
    assert_no_hole(tel, robot, failures)
    # It runs up to the signal: the station reads until it stops (on a host loaded like
    # CI's it runs a few hundred ms behind the robot; unread bytes in the pty are not
    # the station's to lose).
    assert tel[-1][1] >= t_stop - 0.5


def test_second_station_on_the_same_port_is_told_it_is_busy(robot: PtyRobot) -> None:
    keeper = Keeper()
    first = Session(str(robot.port_path))
    first.add_listener(keeper)
    first.start()
    failures = robot.write_failures
    try:
        with pytest.raises(LinkError, match="busy"):
            Session(str(robot.port_path)).start()
        second = start_station(robot.port_path)
        _, err = second.communicate(timeout=60)
        assert second.returncode == 1
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1, err
        assert "busy" in lines[0]
        assert "Traceback" not in err
        # The first station kept its robot, and the second took no byte from it: all it
        # lost is what the robot could not write while the host was busy starting the second.
        n = len(keeper.telemetry())
        time.sleep(0.3)
        assert len(keeper.telemetry()) > n
        assert first.link_stats().lost <= robot.write_failures - failures
    finally:
        first.close()


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"proto_version": PROTOCOL_VERSION + 1}, "protocol version"),
        ({"spec_hash": SPEC_HASH ^ 0x5A5A5A5A}, "spec"),
    ],
)
def test_version_mismatch_is_refused_with_nothing_shown(
    tmp_path: Path, changes: dict[str, int], words: str
) -> None:
    with PtyRobot(tmp_path / "ttyROBOT", telemetry_hz=500.0, **changes) as robot:  # type: ignore[arg-type]
        keeper = Keeper()
        session = Session(str(robot.port_path))
        session.add_listener(keeper)
        with pytest.raises(ProtocolError, match=words) as caught:
            session.start()
        assert "\n" not in str(caught.value)
        assert keeper.frames == []  # no garbage reached any listener
        session.close()
        station = start_station(robot.port_path)
        _, err = station.communicate(timeout=60)
        assert station.returncode == 1
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1, err
        assert words in lines[0]
