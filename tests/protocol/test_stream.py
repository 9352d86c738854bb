"""StreamDecoder: any chunking, exact counters, recovery after bad regions, never raises,
and the same verdicts as the C decoder on the same bytes."""

from __future__ import annotations

import ctypes
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.codec import DecoderStats, Received, StreamDecoder, encode
from protocol.frame import build_frame, seal
from protocol.messages import CommandMsg, Hello, Params, ParamSet, Telemetry
from protocol.spec import MsgId
from tests.protocol.helpers import c_decode_stream
from tests.protocol.strategies import any_message, seqs


def telemetry(i: int) -> Telemetry:
    return Telemetry(
        i * 2000, -i, i, 16384, 3, -4, 5, 0.5 * i, -0.25, 1.5, 0.0, -i * 7, i * 7,
        0.125, float(i), 3, 0, 800, 0, 0,
    )  # fmt: skip


def frames(n: int, start: int = 0) -> list[bytes]:
    return [encode(telemetry(i), (start + i) & 0xFFFF) for i in range(n)]


def feed_chunks(dec: StreamDecoder, data: bytes, cuts: list[int]) -> list[Received]:
    out: list[Received] = []
    last = 0
    for cut in sorted(set(cuts)):
        out += dec.feed(data[last:cut])
        last = cut
    return out + dec.feed(data[last:])


def zero_stats(**kw: int) -> DecoderStats:
    base = dict(frames=0, bytes=0, crc_errors=0, framing_errors=0, version_errors=0,
                unknown_ids=0, seq_gaps=0, lost_frames=0)  # fmt: skip
    base.update(kw)
    return DecoderStats(**base)


@settings(max_examples=60, deadline=None)
@given(
    msgs=st.lists(st.tuples(any_message(), seqs), min_size=1, max_size=30),
    cuts=st.lists(st.integers(0, 3000), max_size=40),
)
def test_any_chunking_gives_the_same_frames(msgs: list, cuts: list[int]) -> None:
    data = b"".join(encode(m, s) for m, s in msgs)
    dec = StreamDecoder()
    out = feed_chunks(dec, data, [c % (len(data) + 1) for c in cuts])
    assert out == [Received(s, m) for m, s in msgs]
    st_ = dec.stats
    assert st_.frames == len(msgs) and st_.bytes == len(data)
    assert st_.crc_errors == st_.framing_errors == st_.version_errors == st_.unknown_ids == 0


def test_partial_frame_is_kept_between_feeds() -> None:
    f = frames(1)[0]
    dec = StreamDecoder()
    assert dec.feed(f[:30]) == []
    assert dec.feed(f[30:-1]) == []
    assert dec.feed(f[-1:]) == [Received(0, telemetry(0))]
    assert dec.feed(b"") == []


def test_counters_are_exact() -> None:
    good = frames(10)  # seq 0..9
    bad_crc = bytearray(good[3])
    bad_crc[10] ^= 0x04
    head = bytes([1, MsgId.PARAM_GET, 3, 0, 1, 0])  # version 1 header, good CRC
    version1 = seal(head)
    unknown = build_frame(0x7E, 5, b"")  # seq 5: counted in the sequence, not a frame
    short_telemetry = build_frame(MsgId.TELEMETRY, 6, b"\x00" * 10)  # seq 6: length error
    stream = (
        good[0] + good[1] + good[2]
        + bytes(bad_crc)                 # seq 3 lost: CRC error
        + version1                       # version error, not in the sequence
        + good[4]
        + unknown + short_telemetry      # seq 5, 6: good CRC, counted by the sequence
        + b"\x00\x00"                    # empty frames: nothing
        + b"\x07\x11\x22\x00"            # too short for a frame: framing error
        + good[9]                        # seq 7, 8 missing: one gap of 2
    )  # fmt: skip
    dec = StreamDecoder()
    out = feed_chunks(dec, stream, [7, 100, 101, 333])
    assert [r.seq for r in out] == [0, 1, 2, 4, 9]
    assert dec.stats == zero_stats(
        frames=5,
        bytes=len(stream),
        crc_errors=1,
        framing_errors=2,
        version_errors=1,
        unknown_ids=1,
        seq_gaps=2,  # 2 -> 4 and 6 -> 9
        lost_frames=1 + 2,
    )


def test_sequence_wraps_without_a_gap_and_counts_losses_across_the_wrap() -> None:
    dec = StreamDecoder()
    out = dec.feed(b"".join(frames(4, start=65534)))  # 65534, 65535, 0, 1
    assert [r.seq for r in out] == [65534, 65535, 0, 1]
    assert dec.stats.seq_gaps == 0
    # Expected 2; 65533 is 5 behind (a backward jump): a gap, nothing lost.
    dec.feed(encode(telemetry(0), 65533))
    assert (dec.stats.seq_gaps, dec.stats.lost_frames) == (1, 0)
    # Expected 65534; 2 is 4 ahead across the wrap (65534, 65535, 0, 1 lost).
    dec.feed(encode(telemetry(0), 2))
    assert (dec.stats.seq_gaps, dec.stats.lost_frames) == (2, 4)
    dec2 = StreamDecoder()
    dec2.feed(encode(telemetry(0), 65535) + encode(telemetry(0), 3))  # lost 0, 1, 2
    assert (dec2.stats.seq_gaps, dec2.stats.lost_frames) == (1, 3)


@pytest.mark.parametrize("start", [0, 1000, 65536 - 70, 65536 - 64, 65536 - 10])
def test_whole_chunks_in_order_decode_like_frame_by_frame(start: int) -> None:
    """The in-order bulk path (two byte-plane compares, no Python loop) against the
    frame-by-frame path, for chunks that end before, at and across the wrap."""
    data = frames(64 * 3, start=start)
    bulk = StreamDecoder()
    got = [r for i in range(0, len(data), 64) for r in bulk.feed(b"".join(data[i : i + 64]))]
    single = StreamDecoder()
    want = [r for f in data for r in single.feed(f)]
    assert got == want
    assert [r.seq for r in got] == [(start + i) & 0xFFFF for i in range(len(data))]
    assert bulk.stats == single.stats
    assert bulk.stats.seq_gaps == 0
    # A frame missing in the middle of the next whole chunk: one gap, one lost.
    nxt = frames(64, start=start + len(data))
    del nxt[30]
    bulk.feed(b"".join(nxt))
    assert (bulk.stats.seq_gaps, bulk.stats.lost_frames) == (1, 1)
    assert bulk.stats.frames == len(data) + 63


def test_backward_jump_is_a_gap_without_losses_and_reset_forgets_the_sequence() -> None:
    dec = StreamDecoder()
    dec.feed(b"".join(frames(5, start=100)))  # 100..104
    dec.feed(encode(telemetry(0), 0))  # a reboot: far behind
    assert (dec.stats.seq_gaps, dec.stats.lost_frames) == (1, 0)
    dec.reset_sequence()
    dec.feed(encode(telemetry(0), 40000))
    assert (dec.stats.seq_gaps, dec.stats.lost_frames) == (1, 0)
    dec.feed(encode(telemetry(0), 40002))
    assert (dec.stats.seq_gaps, dec.stats.lost_frames) == (2, 1)


@pytest.mark.parametrize(
    "region",
    [
        b"\x13\x37\xff\x80\x02\x00",  # garbage with a delimiter
        b"\x55" * 500,  # a long run with no delimiter: oversize, skipped to the next 0x00
        bytes(range(1, 256)) * 3 + b"\x00",
        b"\x00" * 50,
        encode(telemetry(7), 7)[:25],  # a truncated frame (its tail is lost)
    ],
    ids=["garbage", "oversize", "ramp", "zeros", "truncated"],
)
def test_recovers_every_intact_frame_after_a_bad_region(region: bytes) -> None:
    before, after = frames(3), frames(3, start=3)
    stream = b"".join(before) + region + b"".join(after)
    for cuts in ([], list(range(0, len(stream), 13)), [len(b"".join(before)) + 3]):
        dec = StreamDecoder()
        out = feed_chunks(dec, stream, cuts)
        seqs_out = [r.seq for r in out]
        # A region without a trailing 0x00 merges with the first following frame (lost);
        # every frame after that is recovered.
        lost_first = not region.endswith(b"\x00")
        assert seqs_out == [0, 1, 2] + ([4, 5] if lost_first else [3, 4, 5])
        assert dec.stats.crc_errors + dec.stats.framing_errors >= (1 if lost_first else 0)


def test_oversize_run_counts_once_whatever_the_chunking() -> None:
    stream = b"\x42" * 1000 + b"\x00" + frames(1)[0]
    for step in (1, 7, 97, 98, 5000):
        dec = StreamDecoder()
        out = feed_chunks(dec, stream, list(range(step, len(stream), step)))
        assert [r.seq for r in out] == [0]
        assert dec.stats.framing_errors == 1, step


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=10))
def test_random_garbage_never_raises(chunks: list[bytes]) -> None:
    dec = StreamDecoder()
    for chunk in chunks:
        for r in dec.feed(chunk):
            assert isinstance(r, Received)
    s = dec.stats
    assert s.bytes == sum(map(len, chunks))
    assert s.frames + s.crc_errors + s.framing_errors + s.version_errors + s.unknown_ids <= (
        sum(c.count(0) for c in chunks) + sum(len(c) for c in chunks) // 98 + 1
    )


def _mixed_stream(rng: random.Random) -> bytes:
    """Frames of every kind with random corruption, truncation and garbage between them."""
    parts: list[bytes] = []
    seq = rng.randrange(65536)
    pool = [
        lambda: telemetry(rng.randrange(1000)),
        lambda: Hello(1, 0, 1, 0, 1, 2, 500, 3, 0, 0, 2, 0),
        lambda: ParamSet(rng.randrange(65536), Params.defaults()),
        lambda: CommandMsg(1, 7, 0.0),
    ]
    for _ in range(rng.randrange(5, 40)):
        frame = bytearray(encode(rng.choice(pool)(), seq))
        seq = (seq + rng.choice([1, 1, 1, 2, 5])) & 0xFFFF
        kind = rng.random()
        if kind < 0.15:
            for _ in range(rng.randrange(1, 4)):
                frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        elif kind < 0.25:
            frame = frame[: rng.randrange(len(frame))]
        elif kind < 0.35:
            frame = bytearray(rng.randbytes(rng.randrange(1, 200))) + frame
        elif kind < 0.4:
            frame = bytearray(build_frame(rng.choice([0x7F, 0x02, 0x11]), seq, rng.randbytes(9)))
        parts.append(bytes(frame))
    return b"".join(parts)


@pytest.mark.parametrize("seed", range(40))
def test_same_verdicts_as_the_c_decoder(clib: ctypes.CDLL, seed: int) -> None:
    rng = random.Random(seed)
    data = _mixed_stream(rng)
    c_frames, c_counts, _ = c_decode_stream(clib, data)
    dec = StreamDecoder()
    cuts = sorted(rng.sample(range(len(data) + 1), k=min(len(data), rng.randrange(0, 30))))
    out = feed_chunks(dec, data, cuts)
    s = dec.stats
    assert [(_id(r), r.seq, _payload(r)) for r in out] == c_frames
    assert (s.frames, s.crc_errors, s.framing_errors, s.version_errors, s.unknown_ids) == (
        c_counts["frames"],
        c_counts["crc_errors"],
        c_counts["framing_errors"],
        c_counts["version_errors"],
        c_counts["unknown_ids"],
    )


def _payload(r: Received) -> bytes:
    from protocol.frame import open_frame

    return open_frame(encode(r.message, r.seq))[4:]


def _id(r: Received) -> int:
    from protocol.codec import message_id

    return int(message_id(r.message))
