"""Framing: COBS, CRC-16/CCITT-FALSE and the wire frame around a body.

Protocol version 2: a frame on the wire is ``COBS(body) | crc3 | 0x00`` with
``body = header | payload``. The CRC-16/CCITT-FALSE is computed over the
COBS-encoded bytes (exactly the wire bytes before ``crc3``) and sent as three
zero-free bytes of 7 bits each with the top bit set (see ``crc3``). Checking
the CRC over the wire bytes, not over the decoded body, makes a flipped COBS
code byte a plain bit error of the CRC codeword (see SPEC.md, "CRC choice").
COBS is the ``cobs`` package's C extension: a Python COBS loop would cost
more per frame than everything else in the decoder together.

This module knows nothing of message layouts (``protocol.codec`` does).
"""

from __future__ import annotations

import binascii
import struct
from array import array
from typing import Final

from cobs import cobs as _cobs

from protocol.errors import CobsError, CrcError, LengthError
from protocol.spec import BODY_MAX, CRC_SIZE, ENCODED_MAX, HEADER_SIZE, PROTOCOL_VERSION

__all__ = [
    "CRC3_BYTES",
    "CRC3_SEGMENT_CHECK",
    "CRC3_VALUES",
    "CRC_INIT",
    "DELIMITER",
    "MIN_BODY",
    "MIN_WIRE",
    "build_body",
    "build_frame",
    "cobs_decode",
    "cobs_encode",
    "crc3",
    "crc3_value",
    "crc16",
    "open_frame",
    "seal",
]

CRC_INIT: Final = 0xFFFF
"""Initial CRC register of CRC-16/CCITT-FALSE."""

DELIMITER: Final = b"\x00"
"""Ends every frame; never appears inside a COBS encoding or in ``crc3``."""

MIN_BODY: Final = HEADER_SIZE
"""Shortest possible body (an empty payload)."""

MIN_WIRE: Final = HEADER_SIZE + 1 + CRC_SIZE
"""Shortest frame on the wire without its delimiter: COBS of a bare header, then crc3."""

_HEADER: Final = struct.Struct("<BBH")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0).

    Parameters
    ----------
    data : bytes
        Input (on the wire: the COBS-encoded body).

    Returns
    -------
    int
        The CRC.

    """
    return binascii.crc_hqx(data, CRC_INIT)


def crc3(crc: int) -> bytes:
    """The three wire bytes of a CRC: 7 bits each, low bits first, top bit set.

    Parameters
    ----------
    crc : int
        A CRC-16, 0..65535.

    Returns
    -------
    bytes
        ``0x80 | crc & 0x7F, 0x80 | crc >> 7 & 0x7F, 0x80 | crc >> 14``: never
        0x00, and the fixed top bits are a format check.

    """
    return bytes((0x80 | crc & 0x7F, 0x80 | crc >> 7 & 0x7F, 0x80 | crc >> 14))


def crc3_value(crc: int) -> int:
    """``crc3(crc)`` read as a little-endian 24-bit integer (one compare per frame).

    Parameters
    ----------
    crc : int
        A CRC-16, 0..65535.

    Returns
    -------
    int
        ``int.from_bytes(crc3(crc), "little")``.

    """
    return 0x808080 | crc & 0x7F | crc << 1 & 0x7F00 | crc << 2 & 0x30000


CRC3_VALUES: Final = array("I", map(crc3_value, range(0x10000)))
"""``CRC3_VALUES[crc] == crc3_value(crc)``: the per-frame trailer check is one lookup."""

CRC3_BYTES: Final = (
    bytes(range(0x80, 0x100)) * 512,
    bytes(b for b in range(0x80, 0x100) for _ in range(128)) * 4,
    b"".join(bytes([b]) * 0x4000 for b in range(0x80, 0x84)),
)
"""``CRC3_BYTES[i][crc] == crc3(crc)[i]``: bulk checks map ``bytes.__getitem__``
over a chunk's CRCs and compare with strided slices of the joined frames."""


def _segment_check_table(position: int) -> tuple[int, ...]:
    # The register after E | t is crc_hqx(t, v) with v = crc16(E): linear over GF(2) in
    # (t, v) together, as is the value w(t) that a well-formed t encodes. So
    # G(t) = crc_hqx(t, w(t)) is the XOR of one term per trailer byte, and t == crc3(v)
    # exactly when the segment's CRC equals G(t) (crc_hqx(t, .) is one-to-one). A byte
    # that no crc3 has there sets a bit above the 16 of a CRC: that compare never holds.
    table = []
    for b in range(256):
        t = bytearray(CRC_SIZE)
        t[position] = b
        w = (t[0] & 0x7F) | (t[1] & 0x7F) << 7 | (t[2] & 0x03) << 14
        well_formed = b >= 0x80 and (position < CRC_SIZE - 1 or b <= 0x83)
        table.append(binascii.crc_hqx(bytes(t), w) | (0 if well_formed else 0x10000 << position))
    return tuple(table)


CRC3_SEGMENT_CHECK: Final = tuple(_segment_check_table(i) for i in range(CRC_SIZE))
"""``crc16(encoded + t) == CRC3_SEGMENT_CHECK[0][t[0]] ^ [1][t[1]] ^ [2][t[2]]`` exactly
when ``t == crc3(crc16(encoded))``: a segment's crc3 is checked by the CRC of the
whole segment, which needs no slice of it."""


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
    """``header | payload`` for one frame (what COBS encodes).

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
        The body (no CRC: that is computed over the encoding, see ``seal``).

    """
    return _HEADER.pack(PROTOCOL_VERSION, msg_id, seq) + payload


def seal(body: bytes) -> bytes:
    """One complete wire frame around any body: ``COBS(body) | crc3 | 0x00``.

    Parameters
    ----------
    body : bytes
        The body (any bytes: tests frame invalid headers with it too).

    Returns
    -------
    bytes
        The frame, delimiter included.

    """
    encoded: bytes = _cobs.encode(body)
    return encoded + crc3(binascii.crc_hqx(encoded, CRC_INIT)) + DELIMITER


def build_frame(msg_id: int, seq: int, payload: bytes) -> bytes:
    """One complete wire frame: ``COBS(header | payload) | crc3 | 0x00``.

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
    return seal(_HEADER.pack(PROTOCOL_VERSION, msg_id, seq) + payload)


def open_frame(frame: bytes) -> bytes:
    """Check the framing of one frame and return its body.

    Checks, in the order the C decoder applies them: size, CRC (over the
    encoded bytes, against ``crc3``), COBS validity, minimum body length.
    Version, id and payload length are the codec's.

    Parameters
    ----------
    frame : bytes
        One frame, with or without its trailing 0x00.

    Returns
    -------
    bytes
        The body (header and payload).

    Raises
    ------
    CobsError
        Empty, a 0x00 inside, longer than a frame of a maximal body, or invalid COBS.
    LengthError
        Shorter than a frame of a bare header, or a body shorter than a header.
    CrcError
        CRC mismatch (a wrong top bit of crc3 included).

    """
    if frame.endswith(DELIMITER):
        frame = frame[:-1]
    if not frame:
        raise CobsError("empty frame")
    if DELIMITER in frame:
        raise CobsError("0x00 inside a frame (more than one frame?)")
    if len(frame) > ENCODED_MAX:
        raise CobsError(
            f"{len(frame)} wire bytes, at most {ENCODED_MAX} fit a {BODY_MAX}-byte body"
        )
    if len(frame) < MIN_WIRE:
        raise LengthError(f"{len(frame)} wire bytes, a header and CRC need {MIN_WIRE}")
    encoded = frame[:-CRC_SIZE]
    if int.from_bytes(frame[-CRC_SIZE:], "little") != crc3_value(
        binascii.crc_hqx(encoded, CRC_INIT)
    ):
        raise CrcError(len(frame))
    body = cobs_decode(encoded)
    if len(body) < MIN_BODY:
        raise LengthError(f"{len(body)}-byte body, a header needs {MIN_BODY}")
    return body
