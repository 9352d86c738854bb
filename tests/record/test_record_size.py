"""Recording size: floats at the robot's float32 precision, and the size of an hour at 500 Hz."""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path

import msgspec
import numpy as np
import pytest

from groundstation.record._schemas import f32_shortest, f32_shortest_array
from groundstation.record.synthetic import SyntheticSession

from .helpers import record_synthetic

F32 = struct.Struct("<f")
SIZE_TARGET_MB_PER_H = 120.0


def as_f32(value: float) -> float:
    return float(F32.unpack(F32.pack(value))[0])


def significant_digits(text: str) -> int:
    mantissa = text.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa.rstrip("0")) or 1


def test_f32_shortest_examples() -> None:
    assert f32_shortest(as_f32(0.1)) == 0.1
    assert repr(f32_shortest(3.6201882362365723)) == "3.6201882"
    assert f32_shortest(-1.2000000476837158) == -1.2
    assert f32_shortest(140.0) == 140.0
    assert math.copysign(1.0, f32_shortest(-0.0)) == -1.0
    assert math.isnan(f32_shortest(math.nan))
    assert f32_shortest(math.inf) == math.inf
    assert f32_shortest(1e300) == 1e300  # beyond float32: left alone
    # A float64 that is no float32 is rounded to one first.
    assert as_f32(f32_shortest(0.024228692454072383)) == as_f32(0.024228692454072383)


def test_f32_shortest_is_numpys_shortest_float32_repr() -> None:
    # numpy's Dragon4 (str of a float32 scalar) is an independent shortest round trip.
    rng = random.Random(3)
    for _ in range(20_000):
        value = as_f32(
            rng.choice(
                [
                    rng.gauss(0.0, 20.0),
                    rng.uniform(-1e6, 1e6),
                    rng.expovariate(1.0) * 1e-30,
                    round(rng.gauss(0.0, 5.0), rng.randint(0, 4)),
                ]
            )
        )
        short = f32_shortest(value)
        assert as_f32(short) == value
        reference = str(np.float32(value))
        assert significant_digits(repr(short)) == significant_digits(reference), (value, reference)
        assert significant_digits(msgspec.json.encode(short).decode()) <= 9


def test_f32_shortest_array_is_f32_shortest_of_each_value() -> None:
    rng = random.Random(4)
    edges = [0.0, -0.0, math.inf, -math.inf, math.nan, 1e39, -1e300, 3.4028234663852886e38,
             1e-45, -1.4e-45, 1e-30, 9.999999e21, 1.0000001e23, 0.1, 140.0]  # fmt: skip
    values = edges + [
        rng.choice([rng.gauss(0.0, 20.0), rng.uniform(-1e12, 1e12), rng.expovariate(1.0) * 1e-20])
        for _ in range(30_000)
    ]
    got = f32_shortest_array(values).tolist()
    for value, vector in zip(values, got, strict=True):
        scalar = f32_shortest(value)
        if math.isnan(scalar):
            assert math.isnan(vector)
        else:
            assert (vector, math.copysign(1.0, vector)) == (scalar, math.copysign(1.0, scalar))
    assert f32_shortest_array([]).shape == (0,)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "387 MB/h measured (synthetic 500 Hz session with /sim/truth, 20 s; 284 MB/h with "
        "f32_shortest floats): the MessageIndex, which @mcap/core's indexed reader requires, "
        "alone costs 16 B per message, 92 MB/h at 1600 messages/s"
    ),
)
def test_an_hour_at_500_hz_with_every_topic_fits_the_target(tmp_path: Path) -> None:
    seconds = 20.0
    path = tmp_path / "size.mcap"
    record_synthetic(path, SyntheticSession(duration_s=seconds, push_s=(seconds / 2,)))
    mb_per_hour = path.stat().st_size / seconds * 3600 / 1e6
    assert mb_per_hour <= SIZE_TARGET_MB_PER_H, f"{mb_per_hour:.1f} MB/h"
