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
