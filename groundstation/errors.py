"""Errors of the station, under the project's one root.

Each subclass also derives from the builtin a caller would naturally catch
(``OSError`` for the link, ``ValueError`` for bad designs), as python-control
does with ``ControlDimension(ValueError)``.
"""

from __future__ import annotations

from protocol.errors import GroundstationError, ProtocolError

__all__ = [
    "BringupError",
    "DesignError",
    "GroundstationError",
    "LinkError",
    "ProtocolError",
    "RecordError",
    "RobotFileError",
    "SimError",
]


class LinkError(GroundstationError, OSError):
    """The serial link cannot be opened, was lost, or the peer is not a compatible robot."""


class DesignError(GroundstationError, ValueError):
    """A gain design or parameter set that must not be sent to the robot."""


class RecordError(GroundstationError, ValueError):
    """An MCAP file that cannot be written or read as a session recording."""


class RobotFileError(GroundstationError, ValueError):
    """A robot file that cannot be read, or describes a robot that cannot exist or stand."""


class SimError(GroundstationError, RuntimeError):
    """The simulated robot could not be started or stopped working."""


class BringupError(GroundstationError, RuntimeError):
    """A bring-up step could not reach a verdict (what the user should do is in the message)."""
