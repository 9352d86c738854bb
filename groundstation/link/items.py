"""What the link hands to its consumer (the session), in arrival order.

The reader thread puts these into one queue, so a consumer sees the port
going down, the robot rebooting and the frames around it in the order they
happened. ``t_ns`` is station time in ns since the Unix epoch, taken when
the bytes were read.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.codec import Received
from protocol.messages import Hello

__all__ = ["FramesReceived", "LinkDown", "LinkItem", "LinkProblem", "LinkUp", "RobotRebooted"]


@dataclass(frozen=True, slots=True)
class FramesReceived:
    """Frames decoded from one read (all got the same receive time)."""

    t_ns: int
    frames: list[Received]


@dataclass(frozen=True, slots=True)
class LinkUp:
    """The robot passed the handshake; ``reconnect`` is False for the first connect.

    ``reboot_reason`` says why the robot is known to have rebooted since the last
    accepted HELLO (e.g. the DTR reset of reopening an Arduino), ``None`` otherwise.
    """

    t_ns: int
    hello: Hello
    reconnect: bool
    reboot_reason: str | None = None


@dataclass(frozen=True, slots=True)
class LinkDown:
    """The port vanished (unplugged) or stopped answering; the link polls for its return."""

    t_ns: int
    reason: str


@dataclass(frozen=True, slots=True)
class RobotRebooted:
    """The robot restarted (uptime went back); its parameters are the boot ones again."""

    t_ns: int
    hello: Hello
    previous: Hello
    reason: str


@dataclass(frozen=True, slots=True)
class LinkProblem:
    """The port is back but the peer failed the handshake (wrong firmware, no HELLO)."""

    t_ns: int
    text: str


LinkItem = FramesReceived | LinkUp | LinkDown | RobotRebooted | LinkProblem
"""Anything the link hands over."""
