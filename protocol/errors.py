"""The exception root of the whole project and the protocol's errors.

``GroundstationError`` lives here, at the bottom of the layering, so that the
protocol package (which must not import ``groundstation``) and the station
share one root. Each subclass formats its own one-line message.
"""

from __future__ import annotations


class GroundstationError(Exception):
    """Root of every error this project raises on purpose."""


class ProtocolError(GroundstationError, ValueError):
    """Bytes that are not a valid frame or message of the wire protocol."""


class CrcError(ProtocolError):
    """The frame's CRC-16 does not match its contents."""

    def __init__(self, length: int) -> None:
        super().__init__(f"CRC mismatch in a {length}-byte frame")


class CobsError(ProtocolError):
    """The bytes are not a valid COBS encoding, or a frame is too long."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"bad COBS framing: {reason}")


class LengthError(ProtocolError):
    """The body is shorter than a header and CRC, or the payload length does not fit the id."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"bad frame length: {reason}")


class VersionError(ProtocolError):
    """The header carries another protocol version."""

    def __init__(self, got: int, want: int) -> None:
        super().__init__(f"protocol version {got} in frame, this station speaks {want}")
        self.got = got
        self.want = want


class UnknownMessageError(ProtocolError):
    """The header carries a message id the spec does not define."""

    def __init__(self, msg_id: int) -> None:
        super().__init__(f"unknown message id 0x{msg_id:02x}")
        self.msg_id = msg_id


class EncodeError(ProtocolError):
    """A message cannot be encoded: a value does not fit its wire type."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"cannot encode: {reason}")
