"""Bulk decoding of TELEMETRY frames into a numpy structured array (logs, replay).

One row per intact TELEMETRY frame, in stream order; every other frame
(other ids, CRC or framing errors) is skipped. The per-frame Python work is
a CRC check over the wire bytes and then a COBS decode, C calls mapped over
the frame list; the field extraction is one numpy view over the joined bodies.
"""

from __future__ import annotations

from binascii import crc_hqx
from functools import partial
from itertools import compress, repeat
from operator import itemgetter
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from cobs import cobs as _cobs

from protocol.frame import CRC3_BYTES, CRC3_VALUES, CRC_INIT
from protocol.spec import (
    CRC_SIZE,
    MESSAGES_BY_ID,
    PROTOCOL_VERSION,
    MsgId,
    WireType,
)

__all__ = ["TELEMETRY_DTYPE", "decode_telemetry"]

_NUMPY_TYPES: Final[dict[WireType, str]] = {
    "u8": "u1",
    "i8": "i1",
    "u16": "<u2",
    "i16": "<i2",
    "u32": "<u4",
    "i32": "<i4",
    "f32": "<f4",
}

_FIELDS: Final = MESSAGES_BY_ID[MsgId.TELEMETRY].fields

# The layout of a whole TELEMETRY body, to view the joined bodies in place.
_BODY_DTYPE: Final = np.dtype(
    [("version", "u1"), ("msg_id", "u1"), ("seq", "<u2")]
    + [(f.name, _NUMPY_TYPES[f.wire_type]) for f in _FIELDS]
)
_BODY_SIZE: Final = _BODY_DTYPE.itemsize
_BODY_LENGTHS: Final = {_BODY_SIZE}
# On the wire: one COBS code byte (bodies are < 254 bytes), then crc3.
_WIRE_SIZE: Final = _BODY_SIZE + 1 + CRC_SIZE
_ENCODED: Final = itemgetter(slice(None, -CRC_SIZE))
_TRAILER: Final = itemgetter(slice(-CRC_SIZE, None))
_CRC3: Final = CRC3_VALUES
_CRC3_LOOKUPS: Final = tuple(t.__getitem__ for t in CRC3_BYTES)
_CRC3_AT: Final = tuple(range(_WIRE_SIZE - CRC_SIZE, _WIRE_SIZE))
_FROM_LE: Final = partial(int.from_bytes, byteorder="little")
_VERSION: Final = bytes([PROTOCOL_VERSION])
_TELEMETRY_ID: Final = bytes([MsgId.TELEMETRY])
_NAMES: Final = ("seq", *(f.name for f in _FIELDS))

_BODY_FIELDS: Final[dict[str, tuple[Any, ...]]] = dict(_BODY_DTYPE.fields or {})

TELEMETRY_DTYPE: Final = np.dtype(
    {
        "names": list(_NAMES),
        "formats": [_BODY_FIELDS[n][0] for n in _NAMES],
        "offsets": [_BODY_FIELDS[n][1] for n in _NAMES],
        "itemsize": _BODY_SIZE,
    }
)
"""Row type of ``decode_telemetry``: ``seq`` then the Telemetry fields.

The rows keep the body layout (itemsize 60: the version and id bytes are
unnamed padding), so decoding copies no field;
``numpy.lib.recfunctions.repack_fields`` gives a packed copy.
"""


def _decode(part: bytes) -> bytes:
    try:
        body: bytes = _cobs.decode(part)
    except _cobs.DecodeError:
        return b""
    return body


def decode_telemetry(buf: bytes) -> npt.NDArray[np.void]:
    """Decode every intact TELEMETRY frame of a byte buffer.

    Parameters
    ----------
    buf : bytes
        Raw link bytes (any number of frames; a partial frame at either end is
        ignored, as is everything that is not an intact TELEMETRY frame).

    Returns
    -------
    numpy.ndarray
        Structured array of dtype ``TELEMETRY_DTYPE``, one row per frame.

    """
    parts = buf.split(b"\x00")
    parts.pop()  # after the last delimiter: incomplete
    # Fast cases first (C loops over the list); filter only when something is off.
    if set(map(len, parts)) != {_WIRE_SIZE}:
        parts = [p for p in parts if len(p) == _WIRE_SIZE]
    encoded = list(map(_ENCODED, parts))
    crcs = list(map(crc_hqx, encoded, repeat(CRC_INIT)))
    wire = b"".join(parts)
    # All good (the usual log): three strided compares; else find the bad ones.
    if any(
        wire[at::_WIRE_SIZE] != bytes(map(lookup, crcs))
        for at, lookup in zip(_CRC3_AT, _CRC3_LOOKUPS, strict=True)
    ):
        crc_ok = list(
            map(int.__eq__, map(_CRC3.__getitem__, crcs), map(_FROM_LE, map(_TRAILER, parts)))
        )
        encoded = list(compress(encoded, crc_ok))
    try:
        bodies = list(map(_cobs.decode, encoded))
    except _cobs.DecodeError:
        bodies = list(map(_decode, encoded))
    if set(map(len, bodies)) != _BODY_LENGTHS:
        bodies = [b for b in bodies if len(b) == _BODY_SIZE]
    good = bodies
    joined = b"".join(good)
    k = len(good)
    rows = np.frombuffer(bytearray(joined), dtype=_BODY_DTYPE)  # bytearray: writable
    if joined[0::_BODY_SIZE] != _VERSION * k or joined[1::_BODY_SIZE] != _TELEMETRY_ID * k:
        rows = rows[(rows["version"] == PROTOCOL_VERSION) & (rows["msg_id"] == MsgId.TELEMETRY)]
    return rows.view(TELEMETRY_DTYPE)
