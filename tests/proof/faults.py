"""Fault injection on a wire byte stream, and an independent oracle of what a decoder must report.

The injector knows which original byte positions it touched, so the frames that
must survive are known from the faults alone. The oracle re-derives every
counter of ``protocol.codec.DecoderStats`` from the corrupted bytes with its
own COBS decoder and table CRC (not ``binascii``) and the contract's check
order, so a test can demand exact equality with the real ``StreamDecoder``.
Both wire layouts are known: version 1 (``COBS(header|payload|crc16)``) and
version 2 (``COBS(header|payload)|crc3``, the CRC over the encoded bytes); the
one in force is ``protocol.spec.PROTOCOL_VERSION``.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

import numpy as np

from protocol import codec
from protocol.messages import (
    Event,
    Hello,
    Message,
    ParamAck,
    Params,
    Telemetry,
    params_hash,
)
from protocol.spec import (
    BODY_MAX,
    CRC_SIZE,
    ENCODED_MAX,
    HEADER_SIZE,
    MESSAGES,
    PROTOCOL_VERSION,
    SPEC_HASH,
    payload_size,
)

# ---- a stream of real frames ---------------------------------------------------------


@dataclass(frozen=True)
class WireStream:
    """Frames laid end to end: ``data`` and where each frame's bytes (delimiter included) lie."""

    data: bytes
    starts: tuple[int, ...]
    ends: tuple[int, ...]  # index of each frame's 0x00 delimiter
    seqs: tuple[int, ...]
    messages: tuple[Message, ...]


def make_stream(n_frames: int, *, seed: int, first_seq: int = 65000) -> WireStream:
    """Mostly TELEMETRY, with a HELLO, an EVENT and a PARAM_ACK now and then (all paths)."""
    rng = random.Random(seed)
    params = Params.defaults()
    parts: list[bytes] = []
    starts: list[int] = []
    ends: list[int] = []
    seqs: list[int] = []
    messages: list[Message] = []
    pos = 0
    angle = 0.0
    for i in range(n_frames):
        seq = (first_seq + i) & 0xFFFF
        message: Message
        if i % 250 == 7:
            message = Hello(1, 1, 0, 0, SPEC_HASH, params_hash(params), 500, i * 2, 0, 0, 2, 0)
        elif i % 97 == 3:
            message = Event(4, 2, rng.randrange(-1000, 1000), rng.uniform(-5, 5), "params applied")
        elif i % 333 == 5:
            message = ParamAck(i & 0xFFFF, 0, 0xFF, params, params_hash(params))
        else:
            angle += rng.gauss(0.0, 0.2)
            raw = [rng.randrange(-32768, 32768) for _ in range(6)]
            message = Telemetry(
                (i * 2000) & 0xFFFFFFFF,
                *raw,
                angle,
                rng.gauss(0, 3),
                angle * 0.98,
                rng.gauss(0, 0.1),
                rng.randrange(-(2**31), 2**31),
                rng.randrange(-(2**31), 2**31),
                rng.uniform(-10, 10),
                rng.uniform(0, 100),
                3,
                0,
                rng.randrange(0, 2000),
                0,
                0,
            )
        frame = codec.encode(message, seq)
        starts.append(pos)
        pos += len(frame)
        ends.append(pos - 1)
        parts.append(frame)
        seqs.append(seq)
        messages.append(message)
    return WireStream(b"".join(parts), tuple(starts), tuple(ends), tuple(seqs), tuple(messages))


# ---- faults ----------------------------------------------------------------------------


@dataclass
class Faulted:
    """The corrupted bytes and the original positions that the faults touched."""

    data: bytes
    touched: set[int] = field(default_factory=set)
    injected: int = 0  # bit flips, bursts, drops or duplicates


def flip_bits(stream: bytes, rate: float, rng: np.random.Generator) -> Faulted:
    """Independent bit errors at ``rate`` per bit."""
    n_bits = len(stream) * 8
    n = int(rng.binomial(n_bits, rate))
    positions = np.unique(rng.choice(n_bits, size=n, replace=False)) if n else np.array([], int)
    buf = bytearray(stream)
    for bit in positions.tolist():
        buf[bit >> 3] ^= 1 << (bit & 7)
    touched = {int(b) >> 3 for b in positions.tolist()}
    return Faulted(bytes(buf), touched, len(positions))


def bursts(stream: bytes, per_byte: float, max_len: int, rng: np.random.Generator) -> Faulted:
    """Bursts of 1..max_len random bytes overwriting the stream (a noisy cable, a glitch)."""
    buf = bytearray(stream)
    starts = np.flatnonzero(rng.random(len(stream)) < per_byte).tolist()
    touched: set[int] = set()
    for s in starts:
        length = int(rng.integers(1, max_len + 1))
        for p in range(s, min(s + length, len(buf))):
            new = int(rng.integers(0, 256))
            if new != buf[p]:  # an unchanged byte is not a fault
                buf[p] = new
                touched.add(p)
    return Faulted(bytes(buf), touched, len(starts))


def drop_bytes(stream: bytes, per_byte: float, rng: np.random.Generator) -> Faulted:
    """Lost bytes (a UART overrun)."""
    drop = set(np.flatnonzero(rng.random(len(stream)) < per_byte).tolist())
    data = bytes(b for i, b in enumerate(stream) if i not in drop)
    return Faulted(data, drop, len(drop))


def duplicate_bytes(stream: bytes, per_byte: float, rng: np.random.Generator) -> Faulted:
    """Bytes received twice. A doubled 0x00 is an empty frame, harmless: not touched."""
    dup = set(np.flatnonzero(rng.random(len(stream)) < per_byte).tolist())
    out = bytearray()
    for i, b in enumerate(stream):
        out.append(b)
        if i in dup:
            out.append(b)
    touched = {i for i in dup if stream[i] != 0}
    return Faulted(bytes(out), touched, len(dup))


def intact_frames(ws: WireStream, touched: set[int]) -> list[int]:
    """Indices of the frames whose bytes, own delimiter and preceding delimiter are untouched."""
    out = []
    for k, (s, e) in enumerate(zip(ws.starts, ws.ends, strict=True)):
        lo = s - 1 if s else 0
        if not any(p in touched for p in range(lo, e + 1)):
            out.append(k)
    return out


# ---- the oracle --------------------------------------------------------------------------


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_ref(data: bytes) -> int:
    """CRC-16/CCITT-FALSE from its own table (independent of binascii)."""
    crc = 0xFFFF
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
    return crc


def cobs_decode_ref(data: bytes) -> bytes | None:
    """COBS decoding as in Cheshire & Baker; None when invalid."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            return None
        out += data[i + 1 : i + code]
        i += code
        if code < 0xFF and i < n:
            out.append(0)
    return bytes(out)


@dataclass
class Expected:
    """What an exact decoder reports for a byte stream (names as ``DecoderStats``)."""

    frames: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    version_errors: int = 0
    unknown_ids: int = 0
    seq_gaps: int = 0
    lost_frames: int = 0
    bodies: list[bytes] = field(default_factory=list)

    def counters(self) -> dict[str, int]:
        return {
            "frames": self.frames,
            "crc_errors": self.crc_errors,
            "framing_errors": self.framing_errors,
            "version_errors": self.version_errors,
            "unknown_ids": self.unknown_ids,
            "seq_gaps": self.seq_gaps,
            "lost_frames": self.lost_frames,
        }


def crc3_ref(crc: int) -> bytes:
    """Version 2's wire form of a CRC-16: three 7-bit groups, low first, top bit set."""
    return bytes((0x80 | (crc & 0x7F), 0x80 | ((crc >> 7) & 0x7F), 0x80 | (crc >> 14)))


def open_v1(seg: bytes) -> tuple[str, bytes | None]:
    """Version 1: ``COBS(header | payload | crc16 BE)``; COBS, length, then CRC."""
    body = cobs_decode_ref(seg)
    if body is None or not HEADER_SIZE + CRC_SIZE <= len(body) <= BODY_MAX:
        return "framing", None
    if crc16_ref(body) != 0:
        return "crc", None
    return "ok", body[:-CRC_SIZE]


def open_v2(seg: bytes) -> tuple[str, bytes | None]:
    """Version 2: ``COBS(header | payload) | crc3``; length, CRC over the wire bytes, COBS."""
    if len(seg) < HEADER_SIZE + 1 + CRC_SIZE:
        return "framing", None
    encoded, check = seg[:-CRC_SIZE], seg[-CRC_SIZE:]
    if crc3_ref(crc16_ref(encoded)) != check:
        return "crc", None
    body = cobs_decode_ref(encoded)
    if body is None or not HEADER_SIZE <= len(body) <= BODY_MAX:
        return "framing", None
    return "ok", body


def seal_ref(body: bytes) -> bytes:
    """A complete frame around any body, CRC correct, in this protocol version's layout."""
    if PROTOCOL_VERSION == 1:
        return cobs_encode_ref(body + crc16_ref(body).to_bytes(2, "big")) + b"\x00"
    encoded = cobs_encode_ref(body)
    return encoded + crc3_ref(crc16_ref(encoded)) + b"\x00"


def cobs_encode_ref(data: bytes) -> bytes:
    """COBS with canonical full blocks (no empty group after a final 0xFF block)."""
    out = bytearray()
    block = bytearray()
    full = False
    for byte in data:
        full = False
        if byte == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out += b"\xff" + block
                block.clear()
                full = True
    if not full or not data:
        out += bytes([len(block) + 1]) + block
    return bytes(out)


# Payload + header length per id (CRC excluded in both versions' bodies here).
PAYLOAD_BODY = {int(m.msg_id): HEADER_SIZE + payload_size(m) for m in MESSAGES}


def oracle(data: bytes) -> Expected:
    """The contract, segment by segment: size, framing and CRC, version, seq, id, length."""
    ex = Expected()
    expected_seq: int | None = None
    open_segment = open_v1 if PROTOCOL_VERSION == 1 else open_v2
    *segments, tail = data.split(b"\x00")
    for seg in segments:
        if not seg:
            continue  # back-to-back delimiters
        if len(seg) > ENCODED_MAX:
            ex.framing_errors += 1
            continue
        verdict, body = open_segment(seg)
        if verdict == "framing":
            ex.framing_errors += 1
            continue
        if verdict == "crc":
            ex.crc_errors += 1
            continue
        assert body is not None
        if body[0] != PROTOCOL_VERSION:
            ex.version_errors += 1
            continue
        seq = body[2] | body[3] << 8
        if expected_seq is not None and seq != expected_seq:
            ex.seq_gaps += 1
            gap = (seq - expected_seq) & 0xFFFF
            if gap < 0x8000:
                ex.lost_frames += gap
        expected_seq = (seq + 1) & 0xFFFF
        length = PAYLOAD_BODY.get(body[1])
        if length is None:
            ex.unknown_ids += 1
            continue
        if len(body) != length:
            ex.framing_errors += 1
            continue
        ex.frames += 1
        ex.bodies.append(body)
    if len(tail) > ENCODED_MAX:
        ex.framing_errors += 1  # an unterminated run too long to be a frame
    return ex


def feed_chunked(decoder: codec.StreamDecoder, data: bytes, rng: random.Random) -> list:
    """Feed ``data`` in chunks of mixed sizes (single bytes up to 4 KiB), like a serial port."""
    out = []
    pos = 0
    sizes = (1, 3, 17, 64, 200, 1024, 4096)
    while pos < len(data):
        n = rng.choice(sizes)
        out += decoder.feed(data[pos : pos + n])
        pos += n
    return out
