"""The handshake rules as pure functions: compatibility and reboot detection."""

from __future__ import annotations

import msgspec
import pytest

from groundstation.link.handshake import IncompatibleRobotError, check_hello, reboot_reason
from protocol.messages import Hello
from protocol.spec import PROTOCOL_VERSION, SPEC_HASH, ResetCause

HELLO = Hello(PROTOCOL_VERSION, 1, 0, 0, SPEC_HASH, 0x1234, 500, 10_000, 1, 0, 2, 0)


def hello(**changes: int) -> Hello:
    return msgspec.structs.replace(HELLO, **changes)


def test_a_matching_robot_passes() -> None:
    check_hello(HELLO, "/dev/ttyACM0")


def test_version_and_spec_hash_mismatches_say_what_differs() -> None:
    with pytest.raises(
        IncompatibleRobotError, match=rf"protocol version 9, this station speaks {PROTOCOL_VERSION}"
    ):
        check_hello(hello(proto_version=9), "/dev/ttyACM0")
    with pytest.raises(IncompatibleRobotError, match=r"spec hash 0x[0-9a-f]{8}, station 0x"):
        check_hello(hello(spec_hash=SPEC_HASH ^ 0xFF), "/dev/ttyACM0")


def test_uptime_going_back_is_a_reboot() -> None:
    reason = reboot_reason(HELLO, hello(uptime_ms=3, reset_cause=int(ResetCause.WATCHDOG)))
    assert reason is not None
    assert "WATCHDOG" in reason
    assert reboot_reason(HELLO, hello(uptime_ms=11_000)) is None


def test_while_connected_a_slow_robot_clock_is_not_a_reboot() -> None:
    # simavr on a busy host: 1 s of station time, 0.5 s of robot uptime.
    assert reboot_reason(HELLO, hello(uptime_ms=10_500)) is None


def test_across_a_reconnect_the_time_that_passed_counts() -> None:
    # Unplugged for 10 s: a robot that kept running is >= 10 s older ...
    assert reboot_reason(HELLO, hello(uptime_ms=20_050), elapsed_ms=10_000) is None
    # ... also when its clock is slow (simulated robot at 60 % of real time) ...
    assert reboot_reason(HELLO, hello(uptime_ms=16_000), elapsed_ms=10_000) is None
    # ... but one up 1 s at the unplug that reads 2 s 10 s later booted again (its
    # uptime did not go back: only the time that passed tells).
    young = hello(uptime_ms=1_000)
    assert reboot_reason(young, hello(uptime_ms=2_000)) is None
    assert reboot_reason(young, hello(uptime_ms=2_000), elapsed_ms=10_000) is not None


def test_a_reboot_before_the_first_heartbeat_is_a_reboot() -> None:
    # Two boot HELLOs, both at uptime 0: the second restarts the sequence (seq 0).
    boot = hello(uptime_ms=0, reset_cause=int(ResetCause.POWER_ON))
    again = hello(uptime_ms=0, reset_cause=int(ResetCause.SOFTWARE))
    reason = reboot_reason(boot, again, seq=0)
    assert reason is not None
    assert "SOFTWARE" in reason
    assert reboot_reason(boot, again, seq=0, elapsed_ms=500.0) is not None
    # The heartbeat that follows a boot is older and later in the sequence ...
    assert reboot_reason(boot, hello(uptime_ms=1_000), seq=520) is None
    # ... and a seq that wrapped to 0 comes with a grown uptime: no reboot.
    assert reboot_reason(HELLO, hello(uptime_ms=11_000), seq=0) is None
    # Without the seq only the uptime tells (equal uptime alone is not a new boot).
    assert reboot_reason(boot, again) is None
