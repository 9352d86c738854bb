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


#: After a reconnect, a HELLO may look younger than expected by this much (ms) without
#: being a new boot: the HELLO is stamped before it is sent and the station may stall.
REBOOT_SLACK_MS = 250.0
#: ... and the robot's clock may run this much slower than the station's over the gap.
#: A real resonator is within 0.5 %; the simulated robot falls behind real time on a
#: loaded host (10 % and more was measured), so only half the elapsed time is required.
REBOOT_MIN_RATE = 0.5


def reboot_reason(
    previous: Hello,
    hello: Hello,
    *,
    elapsed_ms: float | None = None,
    seq: int | None = None,
) -> str | None:
    """Why ``hello`` shows a reboot since ``previous``, or ``None`` when it does not.

    The robot's uptime only grows (the u32 ms counter would wrap only after 49
    days), so a HELLO younger than the previous one is a new boot. While connected
    that is nearly the whole test: every boot starts with a HELLO at uptime ~0, and
    one arrives every second. A reboot before the first heartbeat gives two boot
    HELLOs at the same uptime, so a HELLO that restarts the sequence (``seq`` 0:
    the first frame of a boot) without a younger-than-before uptime is a new boot
    too; a later HELLO never repeats an uptime (each iteration adds >= 1 ms), and a
    wrapped seq of 0 comes with a grown uptime. Across a reconnect (``elapsed_ms``
    given: station time since ``previous`` arrived) the robot may have rebooted
    early in the gap, e.g. through the DTR reset of reopening an Arduino, so its
    uptime must also have grown by at least ``REBOOT_MIN_RATE`` of the time that
    passed, less a slack.

    Parameters
    ----------
    previous
        The last HELLO accepted from this robot.
    hello
        The new HELLO.
    elapsed_ms
        Station time between receiving the two (ms), after a reconnect only.
    seq
        The frame sequence number ``hello`` arrived with, when known.

    """
    expected_ms: float = previous.uptime_ms
    if elapsed_ms is not None:
        expected_ms += elapsed_ms * REBOOT_MIN_RATE - REBOOT_SLACK_MS
    restarted = seq == 0 and hello.uptime_ms <= previous.uptime_ms
    if restarted or hello.uptime_ms < previous.uptime_ms or hello.uptime_ms < expected_ms:
        return (
            f"robot rebooted (uptime {hello.uptime_ms / 1000:.1f} s after "
            f"{previous.uptime_ms / 1000:.1f} s; reset cause "
            f"{_enum_name(ResetCause, hello.reset_cause)})"
        )
    return None
