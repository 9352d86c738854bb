"""Bit errors, bursts, dropped and duplicated bytes through the real ``StreamDecoder``.

For every fault model: each frame the faults did not touch is decoded byte for
byte, no touched frame is accepted, and every counter equals what the
injected faults imply (frames, lost frames and gaps from the touched
positions; CRC vs framing split from an independent re-implementation of the
contract's checks). Each stream starts near seq 65535 so the wrap is crossed.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Callable

import numpy as np
import pytest

from protocol import codec

from .faults import (
    Faulted,
    WireStream,
    bursts,
    drop_bytes,
    duplicate_bytes,
    feed_chunked,
    flip_bits,
    intact_frames,
    make_stream,
    oracle,
)

_STREAMS: dict[tuple[int, int], WireStream] = {}


def stream(n: int, seed: int) -> WireStream:
    key = (n, seed)
    if key not in _STREAMS:
        _STREAMS[key] = make_stream(n, seed=seed)
    return _STREAMS[key]


def check(ws: WireStream, faulted: Faulted, seed: int) -> dict[str, int]:
    """Decode ``faulted`` two ways and compare with what the faults imply; the stats."""
    decoder = codec.StreamDecoder()
    got = feed_chunked(decoder, faulted.data, random.Random(seed))
    stats = decoder.stats
    whole = codec.StreamDecoder()
    got_whole = whole.feed(faulted.data)
    assert whole.stats == stats, "chunking changed the counters"
    assert [(r.seq, r.message) for r in got_whole] == [(r.seq, r.message) for r in got]

    intact = intact_frames(ws, faulted.touched)
    # Every frame not hit is decoded, and nothing else: byte-identical to what was sent.
    assert [r.seq for r in got] == [ws.seqs[k] for k in intact]
    for r, k in zip(got, intact, strict=True):
        sent = ws.data[ws.starts[k] : ws.ends[k] + 1]
        assert codec.encode(r.message, r.seq) == sent, f"frame {k} altered but accepted"

    # Counters from the faults: frames decoded, frames lost between them, gaps.
    assert stats.frames == len(intact)
    assert stats.bytes == len(faulted.data)
    if intact:
        span = intact[-1] - intact[0] + 1
        gaps = sum(1 for a, b in itertools.pairwise(intact) if b != a + 1)
        assert stats.lost_frames == span - len(intact)
        assert stats.seq_gaps == gaps
    assert stats.version_errors == 0  # only a corrupted frame passing its CRC could give one
    assert stats.unknown_ids == 0

    # Every damaged piece counted once, split into CRC and framing as the contract says.
    ex = oracle(faulted.data)
    assert {
        "frames": stats.frames,
        "crc_errors": stats.crc_errors,
        "framing_errors": stats.framing_errors,
        "version_errors": stats.version_errors,
        "unknown_ids": stats.unknown_ids,
        "seq_gaps": stats.seq_gaps,
        "lost_frames": stats.lost_frames,
    } == ex.counters()
    if faulted.injected:
        assert stats.crc_errors + stats.framing_errors > 0
    return ex.counters()


@pytest.mark.parametrize(
    ("rate", "n_frames"),
    [(1e-6, 40_000), (1e-5, 20_000), (1e-4, 10_000), (1e-3, 10_000)],
)
def test_bit_errors_at_rate(rate: float, n_frames: int) -> None:
    seed = int(-np.log10(rate))
    ws = stream(n_frames, seed)
    faulted = flip_bits(ws.data, rate, np.random.default_rng(seed))
    expected_flips = len(ws.data) * 8 * rate
    assert faulted.injected >= 0.5 * expected_flips  # the rate was really applied
    counters = check(ws, faulted, seed)
    # A single flipped bit can hit at most two frames (a delimiter merges two).
    hit = n_frames - counters["frames"]
    assert hit <= 2 * faulted.injected
    assert hit >= faulted.injected // 4


Fault = Callable[[bytes, np.random.Generator], Faulted]

FAULTS: dict[str, Fault] = {
    "bursts of 1-32 bytes": lambda d, g: bursts(d, 2e-4, 32, g),
    "long bursts of up to 300 bytes": lambda d, g: bursts(d, 2e-5, 300, g),
    "dropped bytes": lambda d, g: drop_bytes(d, 2e-4, g),
    "duplicated bytes": lambda d, g: duplicate_bytes(d, 2e-4, g),
    "everything at once": lambda d, g: duplicate_bytes(
        drop_bytes(bursts(flip_bits(d, 1e-4, g).data, 5e-5, 16, g).data, 5e-5, g).data, 5e-5, g
    ),
}


@pytest.mark.parametrize("name", [k for k in FAULTS if k != "everything at once"])
def test_byte_faults(name: str) -> None:
    ws = stream(10_000, 11)
    faulted = FAULTS[name](ws.data, np.random.default_rng(hash(name) & 0xFFFF))
    assert faulted.injected > 5
    check(ws, faulted, 5)


def test_mixed_faults_match_the_oracle() -> None:
    # Stacked faults shift positions, so "touched" is not tracked; the oracle still is exact,
    # and whatever is decoded must be a frame that was sent.
    ws = stream(10_000, 12)
    faulted = FAULTS["everything at once"](ws.data, np.random.default_rng(12))
    decoder = codec.StreamDecoder()
    got = feed_chunked(decoder, faulted.data, random.Random(12))
    sent = set(ws.data.split(b"\x00"))
    for r in got:
        assert codec.encode(r.message, r.seq)[:-1] in sent
    ex = oracle(faulted.data)
    s = decoder.stats
    assert s.frames == ex.frames
    assert (s.crc_errors, s.framing_errors, s.version_errors, s.unknown_ids) == (
        ex.crc_errors,
        ex.framing_errors,
        ex.version_errors,
        ex.unknown_ids,
    )
    assert (s.seq_gaps, s.lost_frames) == (ex.seq_gaps, ex.lost_frames)
    assert 0 < s.frames < 10_000


def test_clean_stream_has_zero_counters() -> None:
    ws = stream(10_000, 1)
    decoder = codec.StreamDecoder()
    got = feed_chunked(decoder, ws.data, random.Random(1))
    assert len(got) == 10_000
    s = decoder.stats
    assert (s.crc_errors, s.framing_errors, s.seq_gaps, s.lost_frames) == (0, 0, 0, 0)
