"""The Python decoder fuzzed with hypothesis: never raises, and agrees with the oracle exactly.

Inputs are random bytes, and real streams with random edits (flips, deletions,
insertions, splices, truncation). For each, ``StreamDecoder`` fed in random
chunks must report exactly the counters of the independent oracle in
``faults.py``, decode exactly the frames the oracle finds, and not depend on
the chunking. (The C parser is fuzzed by libFuzzer in
``tests/protocol/test_c.py::test_fuzz_the_decoder_with_libfuzzer`` and the
firmware's receive path in ``tests/firmware/test_fuzz.py``; both run in CI.)
"""

from __future__ import annotations

import os
import random
import struct

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol import codec

from .faults import feed_chunked, make_stream, oracle, seal_ref

_BASE = make_stream(60, seed=3, first_seq=65520)

SETTINGS = settings(
    # CI: 400 each; the documented long run sets PROOF_FUZZ_EXAMPLES=200000.
    max_examples=int(os.environ.get("PROOF_FUZZ_EXAMPLES", "400")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize="PROOF_FUZZ_EXAMPLES" not in os.environ,
)


def _edit(data: bytes, draw: st.DrawFn) -> bytes:
    buf = bytearray(data)
    for _ in range(draw(st.integers(0, 12))):
        if not buf:
            break
        kind = draw(st.sampled_from(["flip", "delete", "insert", "splice", "zero", "cut"]))
        pos = draw(st.integers(0, len(buf) - 1))
        if kind == "flip":
            buf[pos] ^= 1 << draw(st.integers(0, 7))
        elif kind == "delete":
            del buf[pos : pos + draw(st.integers(1, 40))]
        elif kind == "insert":
            buf[pos:pos] = draw(st.binary(min_size=1, max_size=120))
        elif kind == "splice":
            n = draw(st.integers(1, 200))
            buf[pos:pos] = buf[max(0, pos - n) : pos]
        elif kind == "zero":
            buf[pos] = 0
        else:
            del buf[pos:]
    return bytes(buf)


@st.composite
def mutated_streams(draw: st.DrawFn) -> bytes:
    return _edit(_BASE.data, draw)


def _agree(data: bytes, chunk_seed: int) -> None:
    decoder = codec.StreamDecoder()
    got = feed_chunked(decoder, data, random.Random(chunk_seed))
    ex = oracle(data)
    s = decoder.stats
    assert s.bytes == len(data)
    assert {
        "frames": s.frames,
        "crc_errors": s.crc_errors,
        "framing_errors": s.framing_errors,
        "version_errors": s.version_errors,
        "unknown_ids": s.unknown_ids,
        "seq_gaps": s.seq_gaps,
        "lost_frames": s.lost_frames,
    } == ex.counters()
    assert len(got) == len(ex.bodies)
    for r, body in zip(got, ex.bodies, strict=True):
        assert r.seq == body[2] | body[3] << 8
        assert int(codec.message_id(r.message)) == body[1]
        assert codec.encode(r.message, r.seq) == seal_ref(body) or _has_nan(body)
    whole = codec.StreamDecoder()
    whole.feed(data)
    assert whole.stats == s


def _has_nan(body: bytes) -> bool:
    # A NaN's payload bits may not survive f32 -> float -> f32: no byte comparison then.
    return any(
        struct.unpack_from("<f", body, i)[0] != struct.unpack_from("<f", body, i)[0]
        for i in range(4, len(body) - 3)
    )


@SETTINGS
@given(data=st.binary(max_size=3000), chunk_seed=st.integers(0, 1000))
def test_random_bytes_never_raise_and_match_the_oracle(data: bytes, chunk_seed: int) -> None:
    _agree(data, chunk_seed)


@SETTINGS
@given(data=mutated_streams(), chunk_seed=st.integers(0, 1000))
def test_mutated_streams_match_the_oracle(data: bytes, chunk_seed: int) -> None:
    _agree(data, chunk_seed)


@SETTINGS
@given(
    frames=st.lists(st.binary(min_size=0, max_size=120), max_size=30),
    chunk_seed=st.integers(0, 1000),
)
def test_crc_valid_garbage_bodies_are_counted_by_kind(frames: list[bytes], chunk_seed: int) -> None:
    # Bodies with a correct CRC but arbitrary header, id and length: the checks behind the
    # CRC (version, unknown id, length, seq) are reached, which random bytes rarely do.
    data = b"".join(seal_ref(body) for body in frames if body)
    _agree(data, chunk_seed)
