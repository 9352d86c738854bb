"""The MCAP reader on mutated recordings: a note or a one-line RecordError, never a traceback.

A 2 s synthetic session is recorded once with the real ``Recorder``; each case
mutates a copy (bit flips, zeroed or random ranges, truncation, a cut-out or
repeated range, garbage appended) and then does what ``inspect``/``replay``
do: open, read every message, summarise, and salvage. The only exception
allowed is ``RecordError`` with a one-line message. A file that opens with
no note must also give back exactly the recorded messages: damage must be
said, never shown as data.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from groundstation.errors import RecordError
from groundstation.record import Recorder, open_recording, salvage, summarize
from groundstation.record.synthetic import SyntheticSession, play

N_MUTATIONS = 100


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, list[tuple[str, bytes]]]:
    path = tmp_path_factory.mktemp("mcap") / "good.mcap"
    session = SyntheticSession(duration_s=2.0, push_s=(1.5,), wire=False)
    with Recorder(path, {"firmware_version": "1.2.3"}, chunk_size=64 * 1024) as recorder:
        play(recorder, session.items())
    with open_recording(path) as rec:
        assert rec.complete
        assert not rec.notes
        messages = [(m.topic, m.raw) for m in rec.messages()]
    return path.read_bytes(), messages


def mutate(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    buf = bytearray(data)
    n = len(buf)
    kind = rng.choice(["flip", "flips", "zero", "random", "truncate", "cut", "repeat", "append"])
    pos = rng.randrange(n)
    length = rng.choice([1, 4, 16, 200, 5000])
    if kind == "flip":
        buf[pos] ^= 1 << rng.randrange(8)
    elif kind == "flips":
        for _ in range(rng.randrange(2, 30)):
            buf[rng.randrange(n)] ^= 1 << rng.randrange(8)
    elif kind == "zero":
        buf[pos : pos + length] = bytes(len(buf[pos : pos + length]))
    elif kind == "random":
        buf[pos : pos + length] = rng.randbytes(len(buf[pos : pos + length]))
    elif kind == "truncate":
        del buf[pos:]
    elif kind == "cut":
        del buf[pos : pos + length]
    elif kind == "repeat":
        buf[pos:pos] = buf[pos : pos + length]
    else:
        buf += rng.randbytes(length)
    return f"{kind} at {pos} ({length})", bytes(buf)


def one_line(exc: RecordError) -> None:
    text = str(exc)
    assert text
    assert "\n" not in text, text


def exercise(path: Path, original: list[tuple[str, bytes]]) -> str:
    """Open, read, summarise, salvage; what happened ("error", "noted", "clean")."""
    try:
        rec = open_recording(path)
    except RecordError as exc:
        one_line(exc)
        return "error"
    with rec:
        messages = [(m.topic, m.raw) for m in rec.messages()]
        summary = summarize(rec)
        assert summary is not None
        noted = bool(rec.notes)
        for note in rec.notes:
            assert "\n" not in note
    out = path.with_name(path.stem + ".salvaged.mcap")
    try:
        salvage(path, out, force=True)
    except RecordError as exc:
        one_line(exc)
    if noted:
        return "noted"
    assert messages == original, "damaged file opened without a note and gave other data"
    return "clean"


def test_mutated_recordings_open_with_a_note_or_one_line_error(
    good: tuple[bytes, list[tuple[str, bytes]]], tmp_path: Path
) -> None:
    data, original = good
    rng = random.Random(2026)
    outcomes: dict[str, int] = {}
    for i in range(N_MUTATIONS):
        what, mutated = mutate(data, rng)
        path = tmp_path / f"m{i}.mcap"
        path.write_bytes(mutated)
        try:
            outcome = exercise(path, original)
        except AssertionError as exc:
            raise AssertionError(f"mutation {i} ({what}): {exc}") from exc
        except Exception as exc:
            raise AssertionError(
                f"mutation {i} ({what}): unhandled {type(exc).__name__}: {exc}"
            ) from exc
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        path.unlink()
    assert outcomes.get("noted", 0) + outcomes.get("error", 0) > N_MUTATIONS // 3
