"""batch.decode_telemetry: the same rows as the stream decoder, bad frames skipped."""

from __future__ import annotations

import random

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.batch import TELEMETRY_DTYPE, decode_telemetry
from protocol.codec import StreamDecoder, encode
from protocol.messages import Hello, Telemetry
from protocol.spec import MESSAGES_BY_ID, MsgId
from tests.protocol.strategies import message_of

FIELDS = [f.name for f in MESSAGES_BY_ID[MsgId.TELEMETRY].fields]


def rows_as_messages(arr: np.ndarray) -> list[tuple[int, Telemetry]]:
    return [(int(r["seq"]), Telemetry(*[r[n].item() for n in FIELDS])) for r in arr]


def test_dtype_is_seq_then_the_telemetry_fields() -> None:
    assert TELEMETRY_DTYPE.names == ("seq", *FIELDS)
    assert TELEMETRY_DTYPE["kf_angle_deg"] == np.dtype("<f4")
    assert TELEMETRY_DTYPE["enc_left"] == np.dtype("<i4")
    assert TELEMETRY_DTYPE["t_us"] == np.dtype("<u4")


@settings(max_examples=40, deadline=None)
@given(st.lists(message_of(MESSAGES_BY_ID[MsgId.TELEMETRY]), min_size=1, max_size=50))
def test_matches_the_stream_decoder(msgs: list[Telemetry]) -> None:
    data = b"".join(encode(m, i) for i, m in enumerate(msgs))
    arr = decode_telemetry(data)
    assert len(arr) == len(msgs)
    expected = [(r.seq, r.message) for r in StreamDecoder().feed(data)]
    got = rows_as_messages(arr)
    # f32 columns compare as floats (numpy float32 -> Python float is exact).
    assert got == expected


def test_skips_other_messages_and_bad_frames() -> None:
    rng = random.Random(5)
    t = [Telemetry(i, -i, 0, 1, 2, 3, 4, 0.5, 1.5, -2.5, 0.0, -i, i, 0.25, 1.0, 3, 0, 9, 0, 0)
         for i in range(20)]  # fmt: skip
    parts = []
    for i, m in enumerate(t):
        frame = bytearray(encode(m, i))
        if i % 5 == 2:
            frame[7] ^= 0x20  # corrupted: skipped
        parts.append(bytes(frame))
        if i % 7 == 3:
            parts.append(encode(Hello(1, 0, 1, 0, 5, 6, 500, 7, 0, 0, 2, 0), 999))
        if i == 13:
            parts.append(rng.randbytes(150).replace(b"\x00", b"\x01"))  # merges with 14
    data = b"rest of an earlier frame" + b"".join(parts) + encode(t[0], 77)[:30]
    arr = decode_telemetry(data)
    expected = [
        (r.seq, r.message) for r in StreamDecoder().feed(data) if isinstance(r.message, Telemetry)
    ]
    assert rows_as_messages(arr) == expected
    # 0 merges with the leading partial frame, 14 with the garbage; 2, 7, 12, 17 are corrupted.
    assert [s for s, _ in expected] == [1, 3, 4, 5, 6, 8, 9, 10, 11, 13, 15, 16, 18, 19]


def test_empty_and_garbage_input() -> None:
    assert len(decode_telemetry(b"")) == 0
    assert decode_telemetry(b"").dtype == TELEMETRY_DTYPE
    assert len(decode_telemetry(bytes(range(256)) * 10)) == 0


def test_result_is_writable_and_independent_of_the_input() -> None:
    data = bytearray(encode(Telemetry(*range(20)), 4))
    arr = decode_telemetry(bytes(data))
    arr["u"][0] = 99.0
    assert arr["u"][0] == 99.0
    assert arr["seq"][0] == 4 and arr["gz"][0] == 6
