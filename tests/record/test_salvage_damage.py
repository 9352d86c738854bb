"""Salvage of damaged recordings keeps every intact message, says what was lost, keeps the source.

The damaged files are real recorder output (a flushed ``.part``, as a running
recorder leaves it) with bytes changed at known places; the reference is the
same recording finished, read back with the mcap library's own reader (and
the TypeScript one for the salvaged file). A full disk is a real tmpfs.
"""

from __future__ import annotations

import hashlib
import os
import random
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

from groundstation.errors import RecordError
from groundstation.record import salvage, salvage_leftovers
from groundstation.record._mcapfile import (
    ChunkSpan,
    chunk_messages,
    read_chunk,
    read_chunk_spans,
    read_quick_summary,
)
from groundstation.record.synthetic import SyntheticSession

from .helpers import ROOT, live_part, tmpfs, verify_with_node

Key = tuple[str, int, bytes]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=ROOT,
    )


def messages_of(path: Path) -> Counter[Key]:
    """Every message as (topic, log time, payload), read by the mcap library with CRC checks."""
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return Counter((c.topic, m.log_time, m.data) for _s, c, m in reader.iter_messages())


def indexed_messages(path: Path) -> Counter[Key]:
    """The same through the salvaged file's own summary and chunk index (the fast reader's way)."""
    with path.open("rb") as f:
        summary = read_quick_summary(f)
        assert summary.chunk_index_group is not None
        topics = {cid: c.topic for cid, c in summary.channels.items()}
        found: Counter[Key] = Counter()
        for span in read_chunk_spans(f, summary.chunk_index_group):
            chunk = read_chunk(f, span)
            found.update((topics[c], t, d) for c, t, d in chunk_messages(chunk, None, None, None))
    return found


def chunk_contents(reference: Path, span: ChunkSpan) -> Counter[Key]:
    """The messages one chunk of the finished reference holds."""
    with reference.open("rb") as f:
        summary = read_quick_summary(f)
        chunk = read_chunk(f, span)
    topics = {cid: c.topic for cid, c in summary.channels.items()}
    found = chunk_messages(chunk, None, None, None)
    return Counter((topics[cid], t, data) for cid, t, data in found)


def per_topic(messages: Counter[Key]) -> dict[str, int]:
    counts: Counter[str] = Counter()
    for (topic, _t, _d), n in messages.items():
        counts[topic] += n
    return dict(counts)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[ChunkSpan]]:
    """A flushed ``.part`` of 12 s (about 8 chunks), its finished twin, and its chunks."""
    folder = tmp_path_factory.mktemp("damage")
    part = live_part(folder / "run.mcap.part", SyntheticSession(duration_s=12.0, push_s=(4.0, 9.0)))
    reference = folder / "run.mcap"
    with reference.open("rb") as f:
        summary = read_quick_summary(f)
        assert summary.chunk_index_group is not None
        spans = read_chunk_spans(f, summary.chunk_index_group)
    assert len(spans) >= 5
    assert spans[-1].offset + spans[-1].length < part.stat().st_size  # the .part has them all
    return part, reference, spans


def damaged_copy(part: Path, folder: Path, name: str, offset: int, *, xor: int = 0x40) -> Path:
    data = bytearray(part.read_bytes())
    data[offset] ^= xor
    out = folder / name
    out.write_bytes(bytes(data))
    return out


def test_a_flipped_byte_in_a_middle_chunk_loses_that_chunk_only(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    part, reference, spans = recording
    middle = spans[len(spans) // 2]
    broken = damaged_copy(part, tmp_path, "flip.mcap.part", middle.offset + middle.length // 2)
    before = sha256(broken)
    original = messages_of(reference)
    in_chunk = chunk_contents(reference, middle)
    started = time.perf_counter()
    report = salvage(broken)
    elapsed_s = time.perf_counter() - started
    assert report.output == tmp_path / "flip.mcap"
    salvaged = messages_of(report.output)
    # Every message outside the damaged chunk, and nothing else.
    assert salvaged == original - in_chunk
    assert per_topic(salvaged) == {
        t: n - per_topic(in_chunk).get(t, 0) for t, n in per_topic(original).items()
    }
    assert report.messages == sum(salvaged.values())
    # The report names the lost range: the chunk's bytes, its times, its messages per topic.
    assert len(report.lost) == 1
    lost = report.lost[0]
    assert lost.start_byte == middle.offset
    assert lost.end_byte > middle.offset + middle.length
    assert (lost.start_ns, lost.end_ns) == (middle.start_ns, middle.end_ns)
    assert lost.times_from == "message indexes"
    assert lost.topics == per_topic(in_chunk)
    assert report.lost_topics == per_topic(in_chunk)
    lines = report.loss_lines()
    assert f"bytes {middle.offset}-" in lines[0]
    assert f"the damaged source is kept: {broken}" in lines[-1]
    # The source is kept, unchanged.
    assert broken.exists()
    assert not report.source_removed
    assert sha256(broken) == before
    # The second MCAP implementation reads the result without an error.
    node = verify_with_node(report.output)
    assert node["errors"] == []
    assert node["messages"] == report.messages
    print(  # noqa: T201  (the figure for the proof README)
        f"\nflipped byte in chunk {len(spans) // 2} of {len(spans)}: kept "
        f"{report.messages} of {sum(original.values())} messages, lost "
        f"{sum(in_chunk.values())} ({(middle.end_ns - middle.start_ns) / 1e9:.2f} s); "
        f"salvage {elapsed_s * 1000:.0f} ms"
    )


def test_the_cli_reports_the_loss_and_exits_3(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    part, reference, spans = recording
    middle = spans[len(spans) // 2]
    broken = damaged_copy(part, tmp_path, "cli.mcap.part", middle.offset + middle.length // 3)
    result = run_cli("salvage", str(broken))
    assert result.returncode == 3, result.stderr
    assert result.stderr == ""
    out = result.stdout
    in_chunk = per_topic(chunk_contents(reference, middle))
    lost_line = next(line for line in out.splitlines() if line.startswith("lost: bytes"))
    assert f"bytes {middle.offset}-" in lost_line
    assert "from message indexes" in lost_line
    assert f"/telemetry {in_chunk['/telemetry']}" in lost_line
    assert " UTC" in lost_line
    assert f"the damaged source is kept: {broken}" in out
    assert broken.exists()
    assert (tmp_path / "cli.mcap").exists()


@pytest.mark.parametrize(("byte", "xor"), [(1, 0x10), (1, 0x01), (2, 0x20), (8, 0x80)])
def test_a_damaged_chunk_length_is_read_from_the_chunks_own_fields(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path, byte: int, xor: int
) -> None:
    """The record length (bytes 1-8 of the chunk) too long, too short, or past the file's end."""
    part, reference, spans = recording
    middle = spans[len(spans) // 2]
    broken = damaged_copy(part, tmp_path, "len.mcap.part", middle.offset + byte, xor=xor)
    report = salvage(broken)
    assert report.output is not None
    assert report.lost == ()
    said = f"the chunk at byte {middle.offset} said its record is"
    assert any(said in r for r in report.repaired)
    assert messages_of(report.output) == messages_of(reference)
    node = verify_with_node(report.output)
    assert node["errors"] == []


def test_a_damaged_first_chunk_keeps_the_later_topics(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    part, reference, spans = recording
    first = spans[0]
    # The first chunk also holds every schema and channel record.
    broken = damaged_copy(part, tmp_path, "first.mcap.part", first.offset + first.length // 2)
    report = salvage(broken)
    assert report.output is not None
    assert messages_of(report.output) == messages_of(reference) - chunk_contents(reference, first)
    assert any("given back from this station's topics" in r for r in report.repaired)


def test_a_bad_message_index_is_rebuilt_and_nothing_is_lost(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    part, reference, spans = recording
    middle = spans[len(spans) // 2]
    after = spans[len(spans) // 2 + 1]
    # Between a chunk and the next one: its message indexes (no CRC of their own).
    index_bytes = after.offset - (middle.offset + middle.length)
    broken = damaged_copy(
        part, tmp_path, "index.mcap.part", middle.offset + middle.length + index_bytes // 2
    )
    report = salvage(broken)
    assert report.output is not None
    assert report.lost == ()
    assert any("message indexes" in r and "rebuilt" in r for r in report.repaired)
    assert messages_of(report.output) == messages_of(reference)
    assert report.source_removed  # the output holds everything it held
    node = verify_with_node(report.output)
    assert node["errors"] == []


def test_a_complete_file_counts_its_losses_from_its_statistics(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    _part, reference, spans = recording
    target = spans[1]
    broken = damaged_copy(reference, tmp_path, "done.mcap", target.offset + target.length // 2)
    report = salvage(broken, force=True)
    in_chunk = per_topic(chunk_contents(reference, target))
    assert report.output == tmp_path / "done.salvaged.mcap"
    assert report.lost_topics == in_chunk
    assert report.damaged
    assert broken.exists()


def test_a_full_disk_gives_one_line_and_leaves_nothing(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    part, _reference, spans = recording
    middle = spans[len(spans) // 2]
    broken = damaged_copy(part, tmp_path, "full.mcap.part", middle.offset + middle.length // 2)
    before = sha256(broken)
    with tmpfs(tmp_path / "small", "64k") as small:
        target = small / "out.mcap"
        with pytest.raises(RecordError, match="No space left on device") as caught:
            salvage(broken, target)
        assert "\n" not in str(caught.value)
        assert os.listdir(small) == []
        result = run_cli("salvage", str(broken), "--output", str(target))
        assert result.returncode == 1
        lines = result.stderr.splitlines()
        assert len(lines) == 1, result.stderr
        assert "No space left on device" in lines[0]
        assert "Traceback" not in result.stderr
        assert os.listdir(small) == []  # no .salvage-tmp
    assert sha256(broken) == before


def test_startup_leaves_a_kept_damaged_part_alone(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    part, _reference, spans = recording
    middle = spans[len(spans) // 2]
    broken = damaged_copy(part, tmp_path, "old.mcap.part", middle.offset + middle.length // 2)
    stamp = time.time() - 60
    os.utime(broken, (stamp, stamp))
    first = salvage_leftovers(tmp_path)
    assert [r.source for r in first] == [broken]
    assert first[0].damaged
    assert broken.exists()
    assert salvage_leftovers(tmp_path) == []  # salvaged before: not again, not an error
    assert broken.exists()


def test_any_flipped_bit_loses_at_most_the_chunk_it_hit(
    recording: tuple[Path, Path, list[ChunkSpan]], tmp_path: Path
) -> None:
    """20 random single-bit flips anywhere in a .part (seeded): nothing else is ever lost."""
    part, reference, spans = recording
    original = messages_of(reference)
    contents = {span.offset: chunk_contents(reference, span) for span in spans}
    rng = random.Random(14)
    size = part.stat().st_size
    lost_any = 0
    for trial in range(20):
        offset = rng.randrange(8, size)
        broken = damaged_copy(
            part, tmp_path, f"r{trial}.mcap.part", offset, xor=1 << rng.randrange(8)
        )
        report = salvage(broken, tmp_path / f"r{trial}.mcap")
        assert report.output is not None
        salvaged = indexed_messages(report.output)
        hit = [s for s in spans if s.offset <= offset < s.offset + s.length]
        allowed: Counter[Key] = Counter()
        for span in hit:
            allowed += contents[span.offset]
        assert not salvaged - original, f"flip at {offset}: messages that were never recorded"
        assert not (original - salvaged) - allowed, f"flip at {offset}: lost outside its chunk"
        assert broken.exists() == report.damaged
        lost_any += bool(original - salvaged)
    assert lost_any > 0  # some flips did hit chunk data
