"""Messages <-> wire frames: ``encode``, ``decode`` and the ``StreamDecoder``.

Layering: ``spec`` (tables) -> ``frame`` (COBS, CRC) -> this module (payload
layouts, built once from ``spec`` as precompiled ``struct.Struct`` objects).

The stream decoder is the hot path (every received byte of the link goes
through it), so its loop is written for speed: one ``bytes.split`` per chunk,
then per frame one ``crc_hqx`` call over the wire bytes (the CRC covers the
COBS encoding, so it is checked before decoding), the COBS C extension, one
``unpack_from`` and one msgspec Struct construction; errors are rare and cost
a branch. A chunk of several TELEMETRY frames back to back (the usual read)
takes a bulk path: its checks are C loops over the whole chunk and one COBS
decode, so what remains per frame is the CRC, the unpacking and the Structs.
"""

from __future__ import annotations

import struct
from binascii import crc_hqx
from collections.abc import Callable
from dataclasses import dataclass
from itertools import repeat, starmap
from operator import xor
from typing import Any, Final

import msgspec
import numpy as np
from cobs import cobs as _cobs

from protocol.errors import (
    EncodeError,
    LengthError,
    UnknownMessageError,
    VersionError,
)
from protocol.frame import (
    CRC3_SEGMENT_CHECK,
    CRC3_VALUES,
    CRC_INIT,
    MIN_BODY,
    MIN_WIRE,
    build_frame,
    open_frame,
)
from protocol.messages import (
    CommandAck,
    CommandMsg,
    Event,
    Hello,
    Message,
    ParamAck,
    ParamGet,
    Params,
    ParamSet,
    Telemetry,
)
from protocol.spec import (
    BODY_MAX,
    CRC_SIZE,
    ENCODED_MAX,
    HEADER_SIZE,
    MESSAGES,
    PARAM_FIELDS,
    PROTOCOL_VERSION,
    TEXT_SIZE,
    WIRE_FORMATS,
    MessageSpec,
    MsgId,
)

__all__ = ["DecoderStats", "Received", "StreamDecoder", "decode", "encode", "message_id"]


class Received(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """A decoded frame: its header sequence number and its message."""

    seq: int
    message: Message


@dataclass(frozen=True)
class DecoderStats:
    """Counters of a ``StreamDecoder`` since it was created.

    Parameters
    ----------
    frames : int
        Good frames decoded.
    bytes : int
        Bytes fed.
    crc_errors : int
        Frames with a CRC mismatch (a wrong top bit of crc3 included).
    framing_errors : int
        Too short or oversize (no delimiter within a maximal frame), invalid
        COBS behind a good CRC, or a body length that does not fit its message id.
    version_errors : int
        Good CRC, other protocol version.
    unknown_ids : int
        Good CRC, message id not in the spec.
    seq_gaps : int
        Times the sequence number was not the expected next one.
    lost_frames : int
        Sum of the forward gap sizes: frames that never arrived intact.
        A backward jump (>= 32768 behind: a reboot or a duplicate) counts as
        a gap but loses nothing.

    """

    frames: int
    bytes: int
    crc_errors: int
    framing_errors: int
    version_errors: int
    unknown_ids: int
    seq_gaps: int
    lost_frames: int


# ---- layouts, built once from spec ------------------------------------------------

_PARAMS_FORMAT: Final = "".join(WIRE_FORMATS[p.wire_type] for p in PARAM_FIELDS)
_N_PARAMS: Final = len(PARAM_FIELDS)


def _format(m: MessageSpec) -> str:
    return "<" + "".join(
        _PARAMS_FORMAT if f.wire_type == "params" else WIRE_FORMATS[f.wire_type] for f in m.fields
    )


_STRUCTS: Final[dict[MsgId, struct.Struct]] = {
    m.msg_id: struct.Struct(_format(m)) for m in MESSAGES
}

Builder = Callable[[bytes], Message]
Packer = Callable[[Any], bytes]


def _text(raw: bytes) -> str:
    # NUL-padded ASCII; a non-ASCII byte (firmware bug) must not stop the decoder.
    return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")


def _flat_builder(cls: Callable[..., Message], layout: struct.Struct) -> Builder:
    unpack = layout.unpack_from

    def build(body: bytes) -> Message:
        return cls(*unpack(body, HEADER_SIZE))

    return build


def _build_param_ack(body: bytes) -> Message:
    v = _STRUCTS[MsgId.PARAM_ACK].unpack_from(body, HEADER_SIZE)
    return ParamAck(v[0], v[1], v[2], Params(*v[3 : 3 + _N_PARAMS]), v[3 + _N_PARAMS])


def _build_param_set(body: bytes) -> Message:
    v = _STRUCTS[MsgId.PARAM_SET].unpack_from(body, HEADER_SIZE)
    return ParamSet(v[0], Params(*v[1:]))


def _build_event(body: bytes) -> Message:
    code, level, arg, value, text = _STRUCTS[MsgId.EVENT].unpack_from(body, HEADER_SIZE)
    return Event(code, level, arg, value, _text(text))


def _pack_flat(msg_id: MsgId) -> Packer:
    pack = _STRUCTS[msg_id].pack

    def packer(message: Any) -> bytes:
        return pack(*msgspec.structs.astuple(message))

    return packer


def _pack_param_ack(m: ParamAck) -> bytes:
    params = msgspec.structs.astuple(m.params)
    return _STRUCTS[MsgId.PARAM_ACK].pack(m.request_id, m.status, m.field, *params, m.param_hash)


def _pack_param_set(m: ParamSet) -> bytes:
    return _STRUCTS[MsgId.PARAM_SET].pack(m.request_id, *msgspec.structs.astuple(m.params))


def _pack_event(m: Event) -> bytes:
    try:
        text = m.text.encode("ascii")
    except UnicodeEncodeError:
        raise EncodeError(f"EVENT text {m.text!r} is not ASCII") from None
    if len(text) > TEXT_SIZE:
        raise EncodeError(f"EVENT text is {len(text)} bytes, at most {TEXT_SIZE} fit")
    return _STRUCTS[MsgId.EVENT].pack(m.code, m.level, m.arg, m.value, text)


_CLASSES: Final[dict[MsgId, type[Message]]] = {
    MsgId.HELLO: Hello,
    MsgId.TELEMETRY: Telemetry,
    MsgId.PARAM_ACK: ParamAck,
    MsgId.COMMAND_ACK: CommandAck,
    MsgId.EVENT: Event,
    MsgId.PARAM_SET: ParamSet,
    MsgId.PARAM_GET: ParamGet,
    MsgId.COMMAND: CommandMsg,
}

_BUILDERS: Final[dict[int, Builder]] = {
    **{i: _flat_builder(c, _STRUCTS[i]) for i, c in _CLASSES.items()},
    MsgId.PARAM_ACK: _build_param_ack,
    MsgId.PARAM_SET: _build_param_set,
    MsgId.EVENT: _build_event,
}

_PACKERS: Final[dict[type[Message], tuple[MsgId, Packer]]] = {
    **{c: (i, _pack_flat(i)) for i, c in _CLASSES.items()},
    ParamAck: (MsgId.PARAM_ACK, _pack_param_ack),
    ParamSet: (MsgId.PARAM_SET, _pack_param_set),
    Event: (MsgId.EVENT, _pack_event),
}

_BODY_LENGTHS: Final[dict[int, int]] = {i: HEADER_SIZE + s.size for i, s in _STRUCTS.items()}

# msg_id -> (body length, builder): one dict lookup per frame in the hot loop.
_DISPATCH: Final[dict[int, tuple[int, Builder]]] = {
    i: (_BODY_LENGTHS[i], _BUILDERS[i]) for i in _STRUCTS
}


_TELEMETRY_UNPACK: Final = _STRUCTS[MsgId.TELEMETRY].unpack_from
_TELEMETRY_BODY: Final = _BODY_LENGTHS[MsgId.TELEMETRY]
# On the wire: one COBS code byte (bodies are < 254 bytes), then crc3, then 0x00.
_TELEMETRY_ENCODED: Final = _TELEMETRY_BODY + 1
_TELEMETRY_WIRE: Final = _TELEMETRY_ENCODED + CRC_SIZE
_TELEMETRY_FRAME: Final = _TELEMETRY_WIRE + 1
# A chunk's encodings joined decode (one C call) to the bodies joined by 0x00, so the
# bodies sit _TELEMETRY_ENCODED bytes apart: the layouts skip the joining zero.
_TELEMETRY_FORMAT: Final = _STRUCTS[MsgId.TELEMETRY].format.lstrip("<")
_TELEMETRY_SEQ_FIELDS: Final = struct.Struct("<xxH" + _TELEMETRY_FORMAT + "x")
_TELEMETRY_FIELDS: Final = struct.Struct("<4x" + _TELEMETRY_FORMAT + "x")
_CRC3: Final = CRC3_VALUES
_CHECK0, _CHECK1, _CHECK2 = (t.__getitem__ for t in CRC3_SEGMENT_CHECK)
# Offsets of the crc3 bytes in a TELEMETRY frame, for strided slices of a chunk.
_CRC3_AT: Final = tuple(range(_TELEMETRY_ENCODED, _TELEMETRY_WIRE))
_BULK_MIN: Final = 4
# Sequence numbers as two byte planes, so a chunk whose frames are all in order
# is checked with two C comparisons and built without a Python loop.
_SEQ_LO: Final = bytes(range(256)) * 256
_SEQ_HI: Final = b"".join(bytes([hi]) * 256 for hi in range(256))
_VERSION_BYTE: Final = bytes([PROTOCOL_VERSION])
_TELEMETRY_ID_BYTE: Final = bytes([MsgId.TELEMETRY])

# ---- public API -------------------------------------------------------------------


def message_id(message: Message) -> MsgId:
    """The wire id of a message.

    Parameters
    ----------
    message : Message
        Any message Struct.

    Returns
    -------
    MsgId
        Its id.

    Raises
    ------
    EncodeError
        When ``message`` is not a wire message.

    """
    entry = _PACKERS.get(type(message))
    if entry is None:
        raise EncodeError(f"{type(message).__name__} is not a wire message")
    return entry[0]


def encode(message: Message, seq: int) -> bytes:
    """One complete wire frame for ``message`` (COBS, delimiter included).

    Parameters
    ----------
    message : Message
        The message.
    seq : int
        Sequence number of the frame, 0..65535 (the caller keeps the counter).

    Returns
    -------
    bytes
        The frame.

    Raises
    ------
    EncodeError
        When ``seq`` or a field value does not fit its wire type, or the EVENT
        text is not ASCII of at most 24 bytes.

    """
    entry = _PACKERS.get(type(message))
    if entry is None:
        raise EncodeError(f"{type(message).__name__} is not a wire message")
    if not 0 <= seq <= 0xFFFF:
        raise EncodeError(f"seq {seq} outside 0..65535")
    msg_id, packer = entry
    try:
        payload = packer(message)
    except struct.error as exc:
        raise EncodeError(f"{type(message).__name__}: {exc}") from None
    return build_frame(msg_id, seq, payload)


def decode(frame: bytes) -> Received:
    """Decode one frame (with or without its trailing 0x00).

    Parameters
    ----------
    frame : bytes
        One COBS-encoded frame.

    Returns
    -------
    Received
        Sequence number and message.

    Raises
    ------
    CobsError, LengthError, CrcError, VersionError, UnknownMessageError
        (all ``ProtocolError``) with a one-line message.

    """
    body = open_frame(frame)
    if body[0] != PROTOCOL_VERSION:
        raise VersionError(body[0], PROTOCOL_VERSION)
    entry = _DISPATCH.get(body[1])
    if entry is None:
        raise UnknownMessageError(body[1])
    length, build = entry
    if len(body) != length:
        name = MsgId(body[1]).name
        raise LengthError(f"{name} body is {len(body)} bytes, expected {length}")
    return Received(body[2] | body[3] << 8, build(body))


class StreamDecoder:
    """Incremental decoder: feed any byte chunks, get typed frames and counters.

    Never raises on bad input: a bad frame is counted (see ``DecoderStats``)
    and skipped, and decoding resumes after the next 0x00. A partial frame at
    the end of a chunk is kept for the next ``feed``. Sequence numbers are
    tracked over every CRC-good frame of this protocol version (its header is
    trustworthy even when its id or length is not), so ``lost_frames`` counts
    the frames that never arrived intact.
    """

    def __init__(self) -> None:
        self._pending = b""
        self._discarding = False
        self._expected: int | None = None
        self._frames = 0
        self._bytes = 0
        self._crc_errors = 0
        self._framing_errors = 0
        self._version_errors = 0
        self._unknown_ids = 0
        self._seq_gaps = 0
        self._lost_frames = 0

    @property
    def stats(self) -> DecoderStats:
        """The counters so far."""
        return DecoderStats(
            frames=self._frames,
            bytes=self._bytes,
            crc_errors=self._crc_errors,
            framing_errors=self._framing_errors,
            version_errors=self._version_errors,
            unknown_ids=self._unknown_ids,
            seq_gaps=self._seq_gaps,
            lost_frames=self._lost_frames,
        )

    def reset_sequence(self) -> None:
        """Forget the expected sequence number (after a reconnect or a robot reboot)."""
        self._expected = None

    def feed(self, chunk: bytes) -> list[Received]:
        """Decode the frames completed by ``chunk``.

        Parameters
        ----------
        chunk : bytes
            Received bytes, any length, cut anywhere.

        Returns
        -------
        list of Received
            The good frames completed by this chunk, in order.

        """
        self._bytes += len(chunk)
        if self._discarding:
            # An oversize run was counted already; it ends at the next delimiter.
            end = chunk.find(0)
            if end < 0:
                return []
            chunk = chunk[end + 1 :]
            self._discarding = False
        data = self._pending + chunk if self._pending else chunk
        parts = data.split(b"\x00")
        tail = parts.pop()
        complete = len(data) - len(tail)
        if len(tail) > ENCODED_MAX:
            self._framing_errors += 1
            self._discarding = True
            tail = b""
        self._pending = tail
        if not parts:
            return []
        # The bulk checks pay off from a few frames on; a live link's small reads
        # (one frame or less) go frame by frame. They read the frames in place in
        # ``data``, so they apply when ``data`` starts with the frames, back to back.
        out = None
        if len(parts) >= _BULK_MIN and complete == len(parts) * _TELEMETRY_FRAME:
            out = self._all_telemetry(data, parts)
        if out is None:
            if b"" in parts:
                # Back-to-back delimiters: empty frames, not errors.
                parts = [p for p in parts if p]
            out = self._each(parts)
        self._frames += len(out)
        return out

    def _all_telemetry(self, data: bytes, parts: list[bytes]) -> list[Received] | None:  # noqa: PLR0911
        """The bulk path: every segment an intact TELEMETRY frame (the usual chunk), else None.

        ``parts`` are the segments of ``data`` between its delimiters. The
        checks run as C loops over the whole chunk (``map``, strided slices):
        the CRC of each whole segment against its crc3 bytes read in place
        (``frame.CRC3_SEGMENT_CHECK``), then one COBS decode of all encodings
        joined (valid encodings of bodies shorter than 254 bytes end their
        last block at their end, so the join decodes to the bodies joined by
        0x00; a zero at each joint and the decoded length prove each one
        valid); only the unpacking and the Struct construction are per frame.
        """
        k = len(parts)
        end = k * _TELEMETRY_FRAME
        # A delimiter where each TELEMETRY frame ends: every segment has that length.
        if data[_TELEMETRY_WIRE:end:_TELEMETRY_FRAME] != bytes(k):
            return None
        # The CRC of each whole segment against its crc3 bytes read in place.
        t0, t1, t2 = (data[at:end:_TELEMETRY_FRAME] for at in _CRC3_AT)
        check = map(xor, map(xor, map(_CHECK0, t0), map(_CHECK1, t1)), map(_CHECK2, t2))
        if list(map(crc_hqx, parts, repeat(CRC_INIT))) != list(check):
            return None
        frames = np.frombuffer(data, dtype=np.uint8, count=end).reshape(k, _TELEMETRY_FRAME)
        try:
            joined = _cobs.decode(frames[:, :_TELEMETRY_ENCODED].tobytes())
        except _cobs.DecodeError:
            return None  # CRC-valid garbage: let the frame-by-frame path count it
        step = _TELEMETRY_ENCODED
        if len(joined) != k * step - 1 or joined[_TELEMETRY_BODY::step] != bytes(k - 1):
            return None
        if joined[0::step] != _VERSION_BYTE * k:
            return None
        if joined[1::step] != _TELEMETRY_ID_BYTE * k:
            return None
        joined += b"\x00"  # the last body's joint, for the layouts
        expected = self._expected
        if (
            expected is not None
            and expected + k <= 0x10000
            and joined[2::step] == _SEQ_LO[expected : expected + k]
            and joined[3::step] == _SEQ_HI[expected : expected + k]
        ):
            # No frame lost: the usual case of a healthy link.
            self._expected = (expected + k) & 0xFFFF
            telemetry = starmap(Telemetry, _TELEMETRY_FIELDS.iter_unpack(joined))
            return list(map(Received, range(expected, expected + k), telemetry))
        out: list[Received] = []
        append = out.append
        for v in _TELEMETRY_SEQ_FIELDS.iter_unpack(joined):
            seq = v[0]
            if seq != expected:
                self._count_gap(seq, expected)
            expected = (seq + 1) & 0xFFFF
            append(Received(seq, Telemetry(*v[1:])))
        self._expected = expected
        return out

    def _each(self, parts: list[bytes]) -> list[Received]:
        """Frame by frame: a fast branch for TELEMETRY, ``_slow`` for the rest."""
        out: list[Received] = []
        append = out.append
        telemetry = _TELEMETRY_UNPACK
        expected = self._expected
        for seg in parts:
            if (
                len(seg) == _TELEMETRY_WIRE
                and int.from_bytes(seg[-CRC_SIZE:], "little")
                == _CRC3[crc_hqx(seg[:-CRC_SIZE], CRC_INIT)]
            ):
                try:
                    body = _cobs.decode(seg[:-CRC_SIZE])
                except _cobs.DecodeError:
                    body = b""
                if (
                    len(body) == _TELEMETRY_BODY
                    and body[1] == MsgId.TELEMETRY
                    and body[0] == PROTOCOL_VERSION
                ):
                    seq = body[2] | body[3] << 8
                    if seq != expected:
                        self._count_gap(seq, expected)
                    expected = (seq + 1) & 0xFFFF
                    append(Received(seq, Telemetry(*telemetry(body, HEADER_SIZE))))
                    continue
            # Anything else applies the checks in the C decoder's order.
            self._expected = expected
            received = self._slow(seg)
            expected = self._expected
            if received is not None:
                append(received)
        self._expected = expected
        return out

    def _count_gap(self, seq: int, expected: int | None) -> None:
        if expected is None:
            return  # first frame after start or reset_sequence: nothing to compare
        self._seq_gaps += 1
        gap = (seq - expected) & 0xFFFF
        if gap < 0x8000:
            self._lost_frames += gap

    def _slow(self, seg: bytes) -> Received | None:  # noqa: PLR0911 (one per check, in order)
        n = len(seg)
        if n > ENCODED_MAX or n < MIN_WIRE:
            self._framing_errors += 1
            return None
        encoded = seg[:-CRC_SIZE]
        if int.from_bytes(seg[-CRC_SIZE:], "little") != _CRC3[crc_hqx(encoded, CRC_INIT)]:
            self._crc_errors += 1
            return None
        try:
            body = _cobs.decode(encoded)
        except _cobs.DecodeError:
            self._framing_errors += 1
            return None
        n = len(body)
        if n > BODY_MAX or n < MIN_BODY:
            self._framing_errors += 1
            return None
        if body[0] != PROTOCOL_VERSION:
            self._version_errors += 1
            return None
        seq = body[2] | body[3] << 8
        if seq != self._expected:
            self._count_gap(seq, self._expected)
        self._expected = (seq + 1) & 0xFFFF
        entry = _DISPATCH.get(body[1])
        if entry is None:
            self._unknown_ids += 1
            return None
        if n != entry[0]:
            self._framing_errors += 1
            return None
        return Received(seq, entry[1](body))
