"""The vectorised paths (StreamDecoder's whole-chunk checks, batch.decode_telemetry)
against the frame-by-frame decoder, on crafted frames that pass the CRC but not COBS."""

from __future__ import annotations

import random

import numpy as np
import pytest

from protocol.batch import crc16_rows, decode_telemetry
from protocol.codec import Received, StreamDecoder, encode
from protocol.frame import CRC3_SEGMENT_CHECK, crc3, crc16
from protocol.messages import Hello, Telemetry
from tests.protocol.test_batch import rows_as_messages

ENCODED = len(encode(Telemetry(*range(20)), 0)) - 4  # crc3 and the delimiter


def telemetry(i: int) -> Telemetry:
    return Telemetry(
        i * 2000, -i, i, 16384, 3, -4, 5, 0.5 * i, -0.25, 1.5, 0.0, -i * 7, i * 7,
        0.125, float(i), 3, 0, 800, 0, 0, i % 7, 11_900, -i % 255, i % 255,
    )  # fmt: skip


def good(n: int, start: int = 0) -> list[bytes]:
    return [encode(telemetry(i), (start + i) & 0xFFFF) for i in range(n)]


def sealed(encoded: bytes) -> bytes:
    """``encoded`` as a frame with a correct crc3: the CRC passes, COBS decides."""
    return encoded + crc3(crc16(encoded)) + b"\x00"


# TELEMETRY-long encodings that are not valid COBS, each with a good CRC.
OVERSHOOT = bytes([ENCODED + 1]) + bytes(range(1, ENCODED))  # past its own end
ONTO_NEXT_JOINT = bytes([2 * ENCODED]) + bytes(range(1, ENCODED))  # lands on a later frame
FF_BLOCK = b"\xff" + bytes(range(1, ENCODED))  # a 0xFF block adds no zero
BAD = {"overshoot": OVERSHOOT, "onto_next_joint": ONTO_NEXT_JOINT, "ff_block": FF_BLOCK}


def one_by_one(data: bytes) -> tuple[list[Received], StreamDecoder]:
    """The frame-by-frame path (a chunk of at most one frame never takes the bulk path)."""
    dec = StreamDecoder()
    out: list[Received] = []
    for i in range(0, len(data), 8):
        out += dec.feed(data[i : i + 8])
    return out, dec


@pytest.mark.parametrize("length", [1, 2, 69, 70, 133])
def test_crc16_rows_is_crc16_of_each_row(length: int) -> None:
    rng = np.random.default_rng(length)
    rows = rng.integers(0, 256, size=(300, length), dtype=np.uint8)
    assert crc16_rows(rows).tolist() == [crc16(bytes(r)) for r in rows]


def segment_check(segment: bytes) -> bool:
    t = segment[-3:]
    return crc16(segment) == (
        CRC3_SEGMENT_CHECK[0][t[0]] ^ CRC3_SEGMENT_CHECK[1][t[1]] ^ CRC3_SEGMENT_CHECK[2][t[2]]
    )


def test_the_segment_check_is_the_crc3_check() -> None:
    encoded = encode(telemetry(3), 3)[:ENCODED]
    crc = crc16(encoded)
    for other in range(0x10000):  # every well-formed trailer
        assert segment_check(encoded + crc3(other)) == (other == crc)
    rng = random.Random(2)
    right = crc3(crc)
    for _ in range(50_000):  # malformed ones too: no top bit, a third byte above 0x83
        t = bytes(rng.choice([rng.randrange(1, 256), right[i]]) for i in range(3))
        assert segment_check(encoded + t) == (t == right)


@pytest.mark.parametrize("byte", [0, 1, 2])
def test_a_crc3_without_its_top_bit_in_a_chunk(byte: int) -> None:
    frames = good(10)
    damaged = bytearray(frames[4])
    damaged[ENCODED + byte] &= 0x7F
    frames[4] = bytes(damaged)
    data = b"".join(frames)
    expected, oracle = one_by_one(data)
    dec = StreamDecoder()
    assert dec.feed(data) == expected
    assert dec.stats == oracle.stats and dec.stats.crc_errors == 1


@pytest.mark.parametrize("name", sorted(BAD))
@pytest.mark.parametrize("where", [0, 5, 9])
def test_a_crc_good_cobs_bad_frame_in_a_chunk(name: str, where: int) -> None:
    frames = good(10)
    frames[where] = sealed(BAD[name])
    data = b"".join(frames)
    expected, oracle = one_by_one(data)
    assert len(expected) == 9
    dec = StreamDecoder()
    assert dec.feed(data) == expected
    assert dec.stats == oracle.stats
    assert dec.stats.framing_errors == 1 and dec.stats.crc_errors == 0
    assert rows_as_messages(decode_telemetry(data)) == [(r.seq, r.message) for r in expected]


def test_back_to_back_delimiters_and_other_messages_in_a_chunk() -> None:
    hello = encode(Hello(1, 0, 1, 0, 5, 6, 500, 7, 0, 0, 2, 0), 3)
    frames = good(8)
    data = b"".join(frames[:3]) + b"\x00\x00" + hello + b"".join(frames[3:])
    expected, oracle = one_by_one(data)
    dec = StreamDecoder()
    assert dec.feed(data) == expected
    assert dec.stats == oracle.stats
    assert [r.message for r in expected if isinstance(r.message, Hello)]


def test_batch_over_several_blocks_with_damage_and_gaps() -> None:
    rng = random.Random(7)
    hello = encode(Hello(1, 0, 1, 0, 5, 6, 500, 7, 0, 0, 2, 0), 9)
    parts = []
    for i, intact in enumerate(good(10_000)):
        frame = intact
        if i % 997 == 5:
            frame = sealed(BAD[rng.choice(sorted(BAD))])
        elif i % 1499 == 7:
            damaged = bytearray(intact)
            damaged[rng.randrange(len(intact) - 1)] ^= 0x10
            frame = bytes(damaged)
        parts.append(frame)
        if i % 2999 == 11:
            parts.append(hello)
    data = b"".join(parts)
    expected = [
        (r.seq, r.message) for r in StreamDecoder().feed(data) if isinstance(r.message, Telemetry)
    ]
    oracle = [(r.seq, r.message) for r in one_by_one(data)[0] if isinstance(r.message, Telemetry)]
    assert expected == oracle
    assert 9_970 < len(expected) < 10_000
    assert rows_as_messages(decode_telemetry(data)) == expected


def test_batch_rows_are_in_stream_order_across_blocks() -> None:
    data = b"".join(good(9_000, start=60_000))
    arr = decode_telemetry(data)
    assert arr["seq"].tolist() == [(60_000 + i) & 0xFFFF for i in range(9_000)]
    assert arr["t_us"][-1] == 8_999 * 2000
    assert arr["batt_mv"][0] == 11_900
