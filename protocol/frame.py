"""Framing: CRC-16/CCITT-FALSE, COBS and the wire frame around a body.

A frame on the wire is ``COBS(body) 0x00`` with ``body = header | payload |
crc``. The CRC is appended big-endian, so the CRC over a whole good body is
0: ``binascii.crc_hqx(body, 0xFFFF) == 0`` is the check (one C call).
COBS is the ``cobs`` package's C extension: a Python COBS loop would cost
more per frame than everything else in the decoder together.

This module knows nothing of message layouts (``protocol.codec`` does).
"""

from __future__ import annotations

import binascii
import struct
from typing import Final

from cobs import cobs as _cobs

from protocol.errors import CobsError, CrcError, LengthError
from protocol.spec import BODY_MAX, CRC_SIZE, ENCODED_MAX, HEADER_SIZE, PROTOCOL_VERSION

__all__ = [
    "CRC_INIT",
    "DELIMITER",
    "MIN_BODY",
    "build_body",
    "build_frame",
    "cobs_decode",
    "cobs_encode",
    "crc16",
    "open_frame",
]

CRC_INIT: Final = 0xFFFF
"""Initial CRC register of CRC-16/CCITT-FALSE."""

DELIMITER: Final = b"\x00"
"""Ends every frame; never appears inside a COBS encoding."""

MIN_BODY: Final = HEADER_SIZE + CRC_SIZE
"""Shortest possible body (an empty payload)."""

_HEADER: Final = struct.Struct("<BBH")
_CRC: Final = struct.Struct(">H")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0).

    Parameters
    ----------
    data : bytes
        Input.

    Returns
    -------
    int
        The CRC; 0 for a body with its CRC appended big-endian.

    """
    return binascii.crc_hqx(data, CRC_INIT)


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no delimiter added).

    Parameters
    ----------
    data : bytes
        Input; may contain 0x00.

    Returns
    -------
    bytes
        The encoding, free of 0x00.

    """
    encoded: bytes = _cobs.encode(data)
    return encoded


def cobs_decode(data: bytes) -> bytes:
    """COBS-decode ``data`` (without its delimiter).

    Parameters
    ----------
    data : bytes
        An encoding.

    Returns
    -------
    bytes
        The decoded bytes.

    Raises
    ------
    CobsError
        When ``data`` is not a valid COBS encoding.

    """
    try:
        decoded: bytes = _cobs.decode(data)
    except _cobs.DecodeError as exc:
        raise CobsError(str(exc)) from None
    return decoded


def build_body(msg_id: int, seq: int, payload: bytes) -> bytes:
    """``header | payload | crc`` for one frame.

    Parameters
    ----------
    msg_id : int
        Message id (u8).
    seq : int
        Sequence number, 0..65535.
    payload : bytes
        The packed payload.

    Returns
    -------
    bytes
        The body, CRC appended big-endian.

    """
    head = _HEADER.pack(PROTOCOL_VERSION, msg_id, seq) + payload
    return head + _CRC.pack(binascii.crc_hqx(head, CRC_INIT))


def build_frame(msg_id: int, seq: int, payload: bytes) -> bytes:
    """One complete wire frame: ``COBS(body) 0x00``.

    Parameters
    ----------
    msg_id : int
        Message id (u8).
    seq : int
        Sequence number, 0..65535.
    payload : bytes
        The packed payload.

    Returns
    -------
    bytes
        The frame, delimiter included.

    """
    encoded: bytes = _cobs.encode(build_body(msg_id, seq, payload))
    return encoded + DELIMITER


def open_frame(frame: bytes) -> bytes:
    """Check the framing of one frame and return its body.

    Checks, in the order the C decoder applies them: COBS validity and size,
    minimum length, CRC. Version, id and payload length are the codec's.

    Parameters
    ----------
    frame : bytes
        One COBS-encoded frame, with or without its trailing 0x00.

    Returns
    -------
    bytes
        The body (header, payload, CRC).

    Raises
    ------
    CobsError
        Empty, a 0x00 inside, longer than a body can encode, or invalid COBS.
    LengthError
        Body shorter than a header and CRC.
    CrcError
        CRC mismatch.

    """
    if frame.endswith(DELIMITER):
        frame = frame[:-1]
    if not frame:
        raise CobsError("empty frame")
    if DELIMITER in frame:
        raise CobsError("0x00 inside a frame (more than one frame?)")
    if len(frame) > ENCODED_MAX:
        raise CobsError(
            f"{len(frame)} encoded bytes, at most {ENCODED_MAX} fit a {BODY_MAX}-byte body"
        )
    body = cobs_decode(frame)
    if len(body) < MIN_BODY:
        raise LengthError(f"{len(body)}-byte body, a header and CRC need {MIN_BODY}")
    if binascii.crc_hqx(body, CRC_INIT):
        raise CrcError(len(body))
    return body
