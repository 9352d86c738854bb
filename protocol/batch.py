"""Bulk decoding of TELEMETRY frames into a numpy structured array (logs, replay, export).

One row per intact TELEMETRY frame, in stream order; every other frame
(other ids, CRC or framing errors) is skipped, with the checks of the stream
decoder in its order: wire length, CRC over the encoded bytes against crc3,
COBS, body length, version and id.

Everything is vectorised over the frames, so the cost per frame is a few
numpy element operations, not Python calls:

- the frames are located by one search for the delimiters; equally long
  frames in a row are a strided view of the buffer, others one gather;
- the CRC-16 runs over all frames at once, two bytes a step through a
  65536-entry table (the CRC register is as wide as two bytes, so a step is
  one XOR and one lookup);
- COBS: a TELEMETRY body is shorter than 254 bytes, so a valid encoding ends
  its last block exactly at its end, and the encodings of consecutive frames,
  joined, are one valid COBS encoding of the bodies joined by 0x00. One call
  of the C decoder over a block of frames decodes them all; the joining zeros
  at their places (and the decoded length: a 0xFF code, which adds no zero,
  would shorten it) prove that every single frame was valid. When one is not,
  the block is decoded frame by frame.
"""

from __future__ import annotations

from binascii import crc_hqx
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from cobs import cobs as _cobs

from protocol.frame import CRC3_VALUES, CRC_INIT
from protocol.spec import (
    CRC_SIZE,
    MESSAGES_BY_ID,
    PROTOCOL_VERSION,
    MsgId,
    WireType,
)

__all__ = ["TELEMETRY_DTYPE", "crc16_rows", "decode_telemetry"]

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

# The layout of a whole TELEMETRY body, to view the decoded bodies in place.
_BODY_DTYPE: Final = np.dtype(
    [("version", "u1"), ("msg_id", "u1"), ("seq", "<u2")]
    + [(f.name, _NUMPY_TYPES[f.wire_type]) for f in _FIELDS]
)
_BODY_SIZE: Final = _BODY_DTYPE.itemsize
if _BODY_SIZE >= 254:  # pragma: no cover (a spec change would trip it at import)
    raise AssertionError("a TELEMETRY body of 254 bytes or more needs two COBS code bytes")
# On the wire: one COBS code byte, then crc3, then the delimiter.
_ENCODED_SIZE: Final = _BODY_SIZE + 1
_WIRE_SIZE: Final = _ENCODED_SIZE + CRC_SIZE
_FRAME_SIZE: Final = _WIRE_SIZE + 1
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

The rows keep the body layout (the version and id bytes are unnamed
padding); ``numpy.lib.recfunctions.repack_fields`` gives a packed copy.
"""

_BLOCK_FRAMES: Final = 4096
"""Frames per vectorised step: the CRC's working arrays stay in the CPU cache."""


def _crc_tables() -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint16]]:
    # CRC-16/CCITT-FALSE is not reflected and its register is 16 bits wide, so two
    # message bytes w from register r give the same register as the bytes r ^ w from 0:
    # PAIRS[r ^ w] is the whole step. FIRST[b]: one byte from CRC_INIT (odd lengths).
    one = np.array([crc_hqx(bytes([b]), 0) for b in range(256)], dtype=np.uint16)
    word = np.arange(0x10000, dtype=np.uint16)
    after_high = one[word >> 8]
    pairs = (after_high << 8) ^ one[(after_high >> 8) ^ (word & 0xFF)]
    first = np.array([crc_hqx(bytes([b]), CRC_INIT) for b in range(256)], dtype=np.uint16)
    return pairs.astype(np.uint16), first


_CRC_PAIRS, _CRC_FIRST = _crc_tables()
_CRC3: Final = np.asarray(CRC3_VALUES, dtype=np.uint32)


def crc16_rows(rows: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint16]:
    """``frame.crc16`` of every row of a byte matrix at once.

    Parameters
    ----------
    rows : numpy.ndarray of uint8, shape (n, length)
        One message per row (on the wire: the COBS-encoded bodies).

    Returns
    -------
    numpy.ndarray of uint16, shape (n,)
        The CRC-16/CCITT-FALSE of each row.

    """
    n, length = rows.shape
    if length % 2:
        reg = _CRC_FIRST[rows[:, 0]]
        rest = rows[:, 1:]
    else:
        reg = np.full(n, CRC_INIT, dtype=np.uint16)
        rest = rows
    # Big-endian byte pairs, one contiguous array per pair position (one copy).
    words = np.ascontiguousarray(rest.view(">u2").T, dtype=np.uint16)
    pairs = _CRC_PAIRS
    index = np.empty_like(reg)
    for word in words:
        np.bitwise_xor(reg, word, out=index)
        pairs.take(index, out=reg)
    return reg


def _cobs_one(encoded: bytes) -> bytes:
    try:
        body: bytes = _cobs.decode(encoded)
    except _cobs.DecodeError:
        return b""
    return body


def _bodies(encoded: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """COBS-decode equally long encodings (one per row): the rows of valid TELEMETRY size."""
    k = len(encoded)
    if k == 0:
        return np.empty((0, _BODY_SIZE), dtype=np.uint8)
    joined = encoded.tobytes()
    try:
        decoded: bytes = _cobs.decode(joined)
    except _cobs.DecodeError:
        decoded = b""
    if len(decoded) == k * _ENCODED_SIZE - 1 and decoded[_BODY_SIZE::_ENCODED_SIZE] == bytes(k - 1):
        # Body i starts at i * _ENCODED_SIZE; the last ends with the decoded bytes.
        return np.lib.stride_tricks.as_strided(
            np.frombuffer(decoded, dtype=np.uint8),
            shape=(k, _BODY_SIZE),
            strides=(_ENCODED_SIZE, 1),
            writeable=False,
        )
    # Some encoding is invalid (behind a good CRC: rare): one by one.
    step = _ENCODED_SIZE
    each = [_cobs_one(joined[i : i + step]) for i in range(0, len(joined), step)]
    good = b"".join(b for b in each if len(b) == _BODY_SIZE)
    return np.frombuffer(good, dtype=np.uint8).reshape(-1, _BODY_SIZE)


def _decode_block(frames: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """The bodies of the intact TELEMETRY frames among ``frames`` (one wire frame a row)."""
    encoded = frames[:, :_ENCODED_SIZE]
    trailer = frames[:, _ENCODED_SIZE:_WIRE_SIZE].astype(np.uint32)
    received = trailer[:, 0] | trailer[:, 1] << 8 | trailer[:, 2] << 16
    crc_ok = _CRC3[crc16_rows(encoded)] == received
    if not crc_ok.all():
        encoded = encoded[crc_ok]
    bodies = _bodies(encoded)
    ours = (bodies[:, 0] == PROTOCOL_VERSION) & (bodies[:, 1] == MsgId.TELEMETRY)
    return bodies if ours.all() else bodies[ours]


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
        Structured array of dtype ``TELEMETRY_DTYPE``, one row per frame; writable
        and independent of ``buf``.

    """
    data = np.frombuffer(buf, dtype=np.uint8)
    ends = np.flatnonzero(data == 0)
    starts = np.empty_like(ends)
    starts[:1] = 0
    starts[1:] = ends[:-1] + 1
    # Only frames of a TELEMETRY's wire length can be one (the first segment may be
    # the tail of an earlier frame: its CRC decides).
    starts = starts[ends - starts == _WIRE_SIZE]
    out = np.empty((len(starts), _BODY_SIZE), dtype=np.uint8)
    n = 0
    for at in range(0, len(starts), _BLOCK_FRAMES):
        block = starts[at : at + _BLOCK_FRAMES]
        k = len(block)
        first = int(block[0])
        if int(block[-1]) - first == (k - 1) * _FRAME_SIZE:
            # Back to back (the usual log): a view, no copy.
            frames = data[first : first + k * _FRAME_SIZE].reshape(k, _FRAME_SIZE)
        else:
            frames = data[block[:, None] + np.arange(_WIRE_SIZE)]
        bodies = _decode_block(frames)
        out[n : n + len(bodies)] = bodies
        n += len(bodies)
    return out[:n].view(_BODY_DTYPE).reshape(-1).view(TELEMETRY_DTYPE)
