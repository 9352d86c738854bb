"""The link against a protocol-speaking peer on a real pty, opened through pyserial."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest
from cobs import cobs

from groundstation.errors import LinkError
from groundstation.link import (
    FramesReceived,
    Link,
    LinkConfig,
    LinkDown,
    LinkItem,
    LinkUp,
    RobotRebooted,
)
from groundstation.link.port import open_port
from groundstation.link.pty_robot import PtyRobot
from protocol.errors import ProtocolError
from protocol.messages import Hello, Telemetry
from protocol.spec import PROTOCOL_VERSION, SPEC_HASH, ResetCause

from .conftest import wait_until


def drain(link: Link, seconds: float) -> list[LinkItem]:
    items: list[LinkItem] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        item = link.get(0.02)
        if item is not None:
            items.append(item)
    return items


def wait_item(link: Link, kind: type, timeout_s: float) -> tuple[LinkItem, float]:
    start = time.monotonic()
    while time.monotonic() - start < timeout_s:
        item = link.get(0.01)
        if isinstance(item, kind):
            return item, time.monotonic() - start
    raise AssertionError(f"no {kind.__name__} within {timeout_s} s")


def telemetry_count(items: list[LinkItem]) -> int:
    return sum(
        isinstance(r.message, Telemetry)
        for item in items
        if isinstance(item, FramesReceived)
        for r in item.frames
    )


def test_handshake_returns_the_robots_hello(robot: PtyRobot) -> None:
    with Link(str(robot.port_path)) as link:
        hello = link.open()
        assert hello.spec_hash == SPEC_HASH
        assert hello.mode == int(robot.mode)
        assert link.connected
        first, _ = wait_item(link, LinkUp, 1.0)
        assert isinstance(first, LinkUp)
        assert not first.reconnect
        assert telemetry_count(drain(link, 0.3)) > 50


def test_open_is_fast_when_the_robot_answers_ping_with_hello(port_path: Path) -> None:
    # Heartbeat every 10 s: only the solicited HELLO can make the handshake fast.
    with PtyRobot(port_path, hello_period_s=10.0) as robot, Link(str(port_path)) as link:
        time.sleep(0.05)  # the boot HELLO went out before the station listened
        start = time.monotonic()
        link.open()
        assert time.monotonic() - start < 0.5  # the 10 s heartbeat would take up to 10 s
        assert robot.commands()[0].command == 7  # the PING


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"spec_hash": SPEC_HASH ^ 0x1}, "another protocol spec"),
        ({"proto_version": PROTOCOL_VERSION + 1}, f"protocol version {PROTOCOL_VERSION + 1}"),
    ],
)
def test_incompatible_robot_is_refused_and_nothing_is_delivered(
    port_path: Path, kwargs: dict[str, int], words: str
) -> None:
    with PtyRobot(port_path, **kwargs):  # type: ignore[arg-type]
        link = Link(str(port_path))
        with pytest.raises(ProtocolError, match=words) as info:
            link.open()
        assert "\n" not in str(info.value)
        assert not link.connected
        assert link.get(0.05) is None  # not one frame handed over


def test_silent_port_is_a_clear_error(tmp_path: Path) -> None:
    master, slave = os.openpty()
    try:
        link = Link(LinkConfig(os.ttyname(slave), hello_timeout_s=0.3))
        start = time.monotonic()
        with pytest.raises(LinkError, match="no HELLO") as info:
            link.open()
        assert time.monotonic() - start < 1.5
        assert "no bytes" in str(info.value)
    finally:
        os.close(master)
        os.close(slave)


def test_a_peer_speaking_something_else_is_named_in_the_error() -> None:
    """Frames of another framing (here: COBS frames with a CRC over the other bytes, as
    protocol v1 had) fail the CRC: the error says what that usually means."""
    master, slave = os.openpty()
    try:
        frame = cobs.encode(bytes([1, 1, 0, 0]) + bytes(60)) + b"\x00"

        def babble() -> None:  # after the link opened (and flushed) the port
            for _ in range(20):
                time.sleep(0.02)
                os.write(master, frame * 4)

        threading.Thread(target=babble, daemon=True).start()
        link = Link(LinkConfig(os.ttyname(slave), hello_timeout_s=0.8))
        with pytest.raises(LinkError, match="no HELLO") as info:
            link.open()
        text = str(info.value)
        assert "CRC" in text and "another protocol version" in text
        assert "\n" not in text
    finally:
        os.close(master)
        os.close(slave)


def test_missing_port_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(LinkError, match=r"does not exist") as info:
        Link(str(tmp_path / "ttyNOPE")).open()
    assert "\n" not in str(info.value)


def test_busy_port_is_one_line(robot: PtyRobot) -> None:
    holder = open_port(str(robot.port_path), baudrate=1_000_000, timeout_s=0.05)
    try:
        with pytest.raises(LinkError, match=r"is busy") as info:
            Link(str(robot.port_path)).open()
        assert str(info.value).startswith(f"port {robot.port_path} is busy")
        assert "\n" not in str(info.value)
    finally:
        holder.close()


def test_stats_rates_and_clock(robot: PtyRobot) -> None:
    with Link(str(robot.port_path)) as link:
        link.open()
        items = drain(link, 1.6)
        stats = link.stats()
    received = telemetry_count(items)
    assert stats.connected
    assert stats.state == "connected"
    # 500 Hz nominal; a loaded 2-core host may slow the peer a little.
    assert 250 < stats.frames_per_s < 650
    assert stats.bytes_per_s == pytest.approx(stats.frames_per_s * 64, rel=0.2)
    assert stats.frames >= received
    assert stats.lost == 0
    assert stats.crc_errors == 0
    assert stats.framing_errors == 0
    assert 0.0 <= stats.latency_ms_p50 <= stats.latency_ms_p99 <= stats.latency_ms_max
    # Peer and station share the host's clock: the drift fit finds ~0 ppm.
    assert abs(stats.clock_drift_ppm) < 2000
    assert stats.clock_fit_points >= 3
    # Offset: station epoch minus robot uptime, i.e. about when the robot booted.
    boot_epoch_us = (time.time_ns() - robot.uptime_ms() * 1_000_000) / 1e3
    assert stats.clock_offset_us == pytest.approx(boot_epoch_us, abs=50_000)


def test_dropped_and_corrupted_frames_are_counted_exactly(robot: PtyRobot) -> None:
    with Link(str(robot.port_path)) as link:
        link.open()
        drain(link, 0.2)
        before = link.stats()
        robot.drop_next(7)
        time.sleep(0.1)
        robot.corrupt_next(4)
        time.sleep(0.1)
        robot.drop_next(1)
        drain(link, 0.2)
        after = link.stats()
    assert robot.dropped_on_purpose == 8
    assert robot.corrupted_on_purpose == 4
    assert after.crc_errors - before.crc_errors == 4
    assert after.framing_errors == before.framing_errors
    # A corrupted frame is a lost one too: its sequence number never arrives intact.
    assert after.lost - before.lost == 8 + 4
    assert after.seq_gaps - before.seq_gaps == 3  # 7 dropped, 4 corrupted in a row, 1 dropped


def test_unplug_replug_reconnects_within_a_second(robot: PtyRobot) -> None:
    with Link(str(robot.port_path)) as link:
        link.open()
        wait_item(link, LinkUp, 1.0)
        robot.unplug()
        down, _ = wait_item(link, LinkDown, 1.0)
        assert "lost" in down.reason  # type: ignore[union-attr]
        assert link.state == "reconnecting"
        with pytest.raises(LinkError, match="not connected"):
            link.send(Hello(1, 0, 0, 0, 0, 0, 500, 0, 0, 0, 0, 0))
        time.sleep(0.3)
        robot.replug()
        up, took_s = wait_item(link, LinkUp, 1.0)
        assert isinstance(up, LinkUp)
        assert up.reconnect
        assert up.reboot_reason is None
        assert took_s < 1.0
        assert telemetry_count(drain(link, 0.2)) > 20
        stats = link.stats()
        assert stats.reconnects == 1
        assert stats.lost == 0  # what was sent while unplugged is a disconnect, not a loss


def test_replug_with_a_dtr_reset_reports_the_reboot(robot: PtyRobot) -> None:
    with Link(str(robot.port_path)) as link:
        link.open()
        time.sleep(0.6)  # the reboot must hide more than REBOOT_SLACK_MS of uptime
        robot.unplug()
        wait_item(link, LinkDown, 1.0)
        robot.replug(reboot=True)
        up, _ = wait_item(link, LinkUp, 1.5)
        assert isinstance(up, LinkUp)
        assert up.reboot_reason is not None
        assert "EXTERNAL" in up.reboot_reason


def test_robot_reboot_is_detected_while_connected(robot: PtyRobot) -> None:
    with Link(str(robot.port_path)) as link:
        link.open()
        time.sleep(0.3)
        robot.send(robot.hello())  # a HELLO with 0.3 s of uptime to go back from
        drain(link, 0.05)
        robot.reboot(ResetCause.WATCHDOG)
        item, took_s = wait_item(link, RobotRebooted, 1.0)
        assert isinstance(item, RobotRebooted)
        assert item.hello.uptime_ms < item.previous.uptime_ms
        assert "WATCHDOG" in item.reason
        assert took_s < 0.8
        drain(link, 0.2)
        stats = link.stats()
        assert stats.reboots == 1
        assert stats.lost == 0  # the sequence restarted at 0 without counting a gap


def test_no_reconnect_ends_the_link(robot: PtyRobot) -> None:
    with Link(LinkConfig(str(robot.port_path), reconnect=False)) as link:
        link.open()
        robot.unplug()
        wait_item(link, LinkDown, 1.0)
        wait_until(lambda: link.state == "closed", 1.0)


def test_a_closed_link_opens_again(robot: PtyRobot) -> None:
    link = Link(str(robot.port_path))
    first = link.open()
    link.close()
    assert link.state == "closed"
    time.sleep(0.1)
    second = link.open()
    try:
        assert second.uptime_ms > first.uptime_ms
        assert link.connected
    finally:
        link.close()
