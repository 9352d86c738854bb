"""Bit errors in a frame: every 1- and 2-bit error is rejected (exhaustive, Python), 3-bit
errors sampled in Python and exhaustive in C (``make -C protocol/c bit-errors``).

Protocol versions 2 and 3 compute the CRC over the COBS-encoded bytes and send it as crc3, so
a flipped code byte is a plain bit error of the CRC codeword: CRC-16/CCITT-FALSE (Hamming
distance 4) detects every 1-3 bit error, code bytes, crc3 and delimiter included, and the
exhaustive C run must find none undetected. (Version 1, with the CRC inside the COBS
encoding, let 24 of 22,238,720 3-bit patterns through; SPEC.md, "CRC choice".)
"""

from __future__ import annotations

import itertools
import random
import re
import subprocess

import pytest

from protocol.codec import StreamDecoder, encode
from protocol.messages import CommandMsg, Telemetry
from protocol.spec import CRC_SIZE
from tests.protocol.helpers import load_vectors

FRAME = bytes.fromhex(
    next(v for v in load_vectors() if v["name"] == "telemetry_typical")["frame_hex"]
)
AFTER = encode(CommandMsg(9, 7, 0.0), 1235)
NEXT = encode(CommandMsg(10, 7, 0.0), 1236)
BITS = len(FRAME) * 8
EXPECTED = StreamDecoder().feed(AFTER + NEXT)


def code_byte_positions(frame: bytes) -> set[int]:
    """Indices of the COBS code bytes and the delimiter of an intact frame."""
    out, i = set(), 0
    while i < len(frame) - 1 - CRC_SIZE:  # the COBS part ends where crc3 starts
        out.add(i)
        i += frame[i]
    return out | {len(frame) - 1}


CODE_BYTES = code_byte_positions(FRAME)
DATA_BITS = [b for b in range(BITS) if b // 8 not in CODE_BYTES]


def flip(frame: bytes, bits: tuple[int, ...]) -> bytes:
    out = bytearray(frame)
    for b in bits:
        out[b // 8] ^= 1 << (b % 8)
    return bytes(out)


def verdict(corrupted: bytes) -> tuple[bool, bool]:
    """(nothing came out of the corrupted frame, the frame after next decoded).

    The frame right after may be lost when the flips hit the delimiter (it merges with
    the corrupted frame); the one after that must always decode.
    """
    out = StreamDecoder().feed(corrupted + AFTER + NEXT)
    return out in (EXPECTED, EXPECTED[1:]), out[-1:] == EXPECTED[1:]


def test_the_frame_under_test_is_intact() -> None:
    dec = StreamDecoder()
    (r,) = dec.feed(FRAME)
    assert isinstance(r.message, Telemetry) and r.seq == 1234
    assert len(FRAME) == 73 and len(CODE_BYTES) > 5


def test_every_1_bit_error_is_rejected() -> None:
    results = [verdict(flip(FRAME, (b,))) for b in range(BITS)]
    assert all(rejected for rejected, _ in results)
    assert all(recovered for _, recovered in results)


def test_every_2_bit_error_is_rejected() -> None:
    undetected = []
    not_recovered = []
    for pair in itertools.combinations(range(BITS), 2):
        rejected, recovered = verdict(flip(FRAME, pair))
        if not rejected:
            undetected.append(pair)
        if not recovered:
            not_recovered.append(pair)
    assert undetected == [] and not_recovered == []
    assert len(list(itertools.combinations(range(BITS), 2))) == 170236


def test_sampled_3_bit_errors_in_data_bytes_are_rejected() -> None:
    # 30,000 of the C(len(DATA_BITS), 3) ~ 6.3 M data-byte patterns (all are checked by the
    # C program); fixed seed, so the sample is the same every run.
    rng = random.Random(3)
    for _ in range(30_000):
        bits = tuple(rng.sample(DATA_BITS, 3))
        assert verdict(flip(FRAME, bits)) == (True, True), bits


def test_sampled_3_bit_errors_anywhere_are_rejected() -> None:
    rng = random.Random(33)
    for _ in range(30_000):
        bits = tuple(rng.sample(range(BITS), 3))
        rejected, recovered = verdict(flip(FRAME, bits))
        assert recovered, bits
        assert rejected, bits


@pytest.mark.slow
def test_exhaustive_3_bit_errors_in_c() -> None:
    proc = subprocess.run(
        ["make", "-s", "-C", "protocol/c", "bit-errors"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {}
    for line in proc.stdout.splitlines():
        fields = dict(re.findall(r"(\w+)=(\d+)", line))
        if "bits" in fields:
            rows[int(fields["bits"])] = {k: int(v) for k, v in fields.items()}
    assert set(rows) == {1, 2, 3}
    bits = len(FRAME) * 8
    assert rows[1]["patterns"] == bits == 584
    assert rows[2]["patterns"] == bits * (bits - 1) // 2 == 170236
    assert rows[3]["patterns"] == bits * (bits - 1) * (bits - 2) // 6 == 33025784
    for k in (1, 2, 3):
        # Zero undetected, code bytes, crc3 and delimiter included, and always recovered.
        assert rows[k]["undetected"] == 0
        assert rows[k]["not_recovered"] == 0
        # Most code-byte patterns do reach the CRC check (and fail it): the case v1 missed.
        assert rows[k]["reached_crc_code"] > 0
