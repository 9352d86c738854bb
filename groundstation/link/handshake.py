"""The handshake rules: is this HELLO a robot we can talk to, and did it reboot.

Pure functions, so the rules are testable without a port.
"""

from __future__ import annotations

from protocol.errors import ProtocolError
from protocol.messages import Hello
from protocol.spec import PROTOCOL_VERSION, SPEC_HASH, ResetCause

__all__ = ["IncompatibleRobotError", "check_hello", "describe_hello", "reboot_reason"]


class IncompatibleRobotError(ProtocolError):
    """The robot speaks another protocol version or another build of the spec."""


def _enum_name(enum: type[ResetCause], value: int) -> str:
    try:
        return enum(value).name
    except ValueError:
        return f"#{value}"


def describe_hello(hello: Hello) -> str:
    """One line about the robot: firmware, uptime, reset cause."""
    return (
        f"firmware {hello.fw_major}.{hello.fw_minor}.{hello.fw_patch}, "
        f"up {hello.uptime_ms / 1000:.1f} s, "
        f"reset cause {_enum_name(ResetCause, hello.reset_cause)}, "
        f"params hash 0x{hello.param_hash:08x}"
    )


def check_hello(hello: Hello, url: str) -> None:
    """Refuse a robot whose protocol version or spec hash differs from the station's.

    Raises
    ------
    IncompatibleRobotError
        With one line saying what differs and what to do.

    """
    if hello.proto_version != PROTOCOL_VERSION:
        raise IncompatibleRobotError(
            f"robot on {url} speaks protocol version {hello.proto_version}, "
            f"this station speaks {PROTOCOL_VERSION}: flash matching firmware"
        )
    if hello.spec_hash != SPEC_HASH:
        raise IncompatibleRobotError(
            f"robot on {url} was built from another protocol spec "
            f"(spec hash 0x{hello.spec_hash:08x}, station 0x{SPEC_HASH:08x}): "
            "flash firmware built from this station's protocol"
        )


#: A HELLO may look younger than expected by this much without being a reboot (ms):
#: covers a station stall between reads and the HELLO being stamped before it is sent.
REBOOT_SLACK_MS = 250.0
#: ... plus this fraction of the elapsed time: resonator tolerance (0.5 %) with margin.
REBOOT_SLACK_FRACTION = 0.01


def reboot_reason(previous: Hello, hello: Hello, *, elapsed_ms: float = 0.0) -> str | None:
    """Why ``hello`` shows a reboot since ``previous``, or ``None`` when it does not.

    The robot's uptime only grows, and at the station's pace, also while the
    station was unplugged from it: a HELLO younger than ``previous`` plus the
    station time that passed (less a slack) comes from a new boot. (The u32 ms
    counter would wrap only after 49 days.)

    Parameters
    ----------
    previous
        The last HELLO accepted from this robot.
    hello
        The new HELLO.
    elapsed_ms
        Station time between receiving the two (ms).

    """
    expected_ms = previous.uptime_ms + elapsed_ms * (1.0 - REBOOT_SLACK_FRACTION)
    if hello.uptime_ms < previous.uptime_ms or hello.uptime_ms + REBOOT_SLACK_MS < expected_ms:
        return (
            f"robot rebooted (uptime {hello.uptime_ms / 1000:.1f} s, expected "
            f"{expected_ms / 1000:.1f} s or more; reset cause "
            f"{_enum_name(ResetCause, hello.reset_cause)})"
        )
    return None
