"""Truncated, garbage, empty, not-MCAP and foreign files: what they contain plus a one-line note."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import Writer

from groundstation.errors import RecordError
from groundstation.record import (
    SalvageReport,
    export_csv,
    needs_salvage,
    open_recording,
    salvage,
    salvage_leftovers,
    start_salvage_leftovers,
    summarize,
)
from groundstation.record._mcapfile import (
    MAGIC,
    file_state,
    read_chunk_spans,
    read_quick_summary,
)
from groundstation.record.synthetic import SyntheticSession

from .helpers import ROOT, record_synthetic, verify_with_node


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("good") / "good.mcap"
    record_synthetic(path, SyntheticSession(duration_s=4.0, push_s=(3.0,)))
    return path


def foreign_file(path: Path) -> Path:
    """A plain MCAP written by another tool: other topics, no session metadata, no overview."""
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="some-other-tool/0.1")
        json_schema = writer.register_schema(
            "pose", "jsonschema", json.dumps({"type": "object"}).encode()
        )
        blob_schema = writer.register_schema("Image", "protobuf", b"\x0a\x00")
        pose = writer.register_channel("/pose", "json", json_schema)
        camera = writer.register_channel("/camera", "protobuf", blob_schema)
        for i in range(50):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            writer.add_message(pose, t, json.dumps({"x": i, "nested": {"y": i * 2}}).encode(), t)
            writer.add_message(camera, t, bytes([i]) * 16, t)
        writer.finish()
    return path


def test_empty_file_is_one_line_error(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(RecordError, match="empty file"):
        open_recording(empty)
    result = run_cli("inspect", str(empty))
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "content", [b"hello, this is a text file\n", bytes(random.Random(3).randbytes(5000))]
)
def test_not_mcap_is_one_line_error_with_exit_1(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "notes.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordError, match="not an MCAP file"):
        open_recording(path)
    with pytest.raises(RecordError, match="not an MCAP file"):
        salvage(path)
    if content[0] != ord("h"):
        return  # the CLI once is enough
    for command in (("inspect", str(path)), ("export", str(path), "--csv", str(tmp_path / "c"))):
        result = run_cli(*command)
        assert result.returncode == 1
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1
        assert "not an MCAP file" in lines[0]
    missing = run_cli("inspect", str(tmp_path / "nope.mcap"))
    assert missing.returncode == 1
    assert "no such file" in missing.stderr


def test_truncated_files_open_with_what_they_hold(good: Path, tmp_path: Path) -> None:
    data = good.read_bytes()
    with open_recording(good) as full:
        total = full.topics["/telemetry"].count
    previous = -1
    for share in (0.1, 0.35, 0.6, 0.9, 0.999):
        cut = tmp_path / f"cut{share}.mcap"
        cut.write_bytes(data[: int(len(data) * share)])
        assert needs_salvage(cut)
        with open_recording(cut) as recording:
            assert not recording.complete
            assert any("unfinished recording" in n and "salvage" in n for n in recording.notes)
            count = recording.topics.get("/telemetry")
            n = count.count if count else 0
            assert previous <= n <= total
            previous = n
            summary = summarize(recording)
            assert summary.notes == recording.notes
            listed = sum(1 for _ in recording.messages(["/telemetry"]))
            assert listed == n
    assert previous > 0
    result = run_cli("inspect", str(cut), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["complete"] is False
    assert report["topics"]["/telemetry"] == previous
    assert any("salvage" in note for note in report["notes"])


def test_header_only_and_magic_only(tmp_path: Path) -> None:
    magic = tmp_path / "magic.mcap"
    magic.write_bytes(MAGIC)
    with open_recording(magic) as recording:
        assert recording.message_count == 0
        assert any("no messages" in n for n in recording.notes)
    report = salvage(magic)
    assert report.messages == 0
    assert report.output is not None
    with open_recording(report.output) as salvaged:
        assert salvaged.complete
        assert salvaged.message_count == 0


def test_garbage_inside_a_chunk_is_skipped_and_the_rest_kept(good: Path, tmp_path: Path) -> None:
    data = bytearray(good.read_bytes())
    with good.open("rb") as f:
        summary = read_quick_summary(f)
        assert summary.chunk_index_group is not None
        spans = read_chunk_spans(f, summary.chunk_index_group)
    middle = spans[len(spans) // 2]
    at = middle.offset + middle.length // 2
    data[at : at + 64] = bytes(random.Random(7).randbytes(64))
    broken = tmp_path / "garbage.mcap"
    broken.write_bytes(bytes(data))
    # Magic at both ends: it looks complete, but its data section is damaged.
    with open_recording(broken) as recording:
        assert recording.complete
        total = recording.message_count
        read = sum(1 for _ in recording.messages())
        assert 0 < read < total
        assert any("damaged chunk" in n for n in recording.notes)
    assert salvage(broken).was_complete
    report = salvage(broken, force=True)
    assert report.output == tmp_path / "garbage.salvaged.mcap"
    assert report.stop_reason is not None
    assert [r.start_byte for r in report.lost] == [middle.offset]
    # The reader stops at the damaged chunk; salvage also keeps the chunks after it.
    assert report.messages > read
    assert report.lost_topics is not None
    assert report.messages + sum(report.lost_topics.values()) == total
    assert broken.exists()  # the source is never removed
    with open_recording(report.output) as salvaged:
        assert salvaged.complete
        assert salvaged.notes == []
        assert salvaged.message_count == report.messages
        assert sum(1 for _ in salvaged.messages()) == report.messages


def test_foreign_file_opens_with_a_note_and_exports(tmp_path: Path) -> None:
    path = foreign_file(tmp_path / "other.mcap")
    with open_recording(path) as recording:
        assert recording.complete
        assert recording.library == "some-other-tool/0.1"
        assert {t: i.count for t, i in recording.topics.items()} == {"/pose": 50, "/camera": 50}
        assert any("not a groundstation recording" in n for n in recording.notes)
        summary = summarize(recording)
        assert summary.J_end is None
        assert summary.settling_time_s is None
        assert summary.frames_lost is None
        report = export_csv(recording, tmp_path / "csv")
    assert report.skipped == ["/camera"]
    lines = (tmp_path / "csv" / "pose.csv").read_text().splitlines()
    assert lines[0] == "log_time_ns,t_s,x,nested.y"
    assert len(lines) == 51
    assert lines[2].endswith(",1,2")
    result = run_cli("inspect", str(path))
    assert result.returncode == 0
    assert "not a groundstation recording" in result.stdout


def test_salvage_of_a_complete_file_and_of_a_finished_part(good: Path, tmp_path: Path) -> None:
    report = salvage(good)
    assert report.was_complete
    assert report.output == good
    part = tmp_path / "late.mcap.part"
    part.write_bytes(good.read_bytes())  # finished but never renamed
    report = salvage(part)
    assert report.was_complete
    assert report.output == tmp_path / "late.mcap"
    assert file_state(tmp_path / "late.mcap").kind == "complete"
    assert not part.exists()


def test_salvage_leftovers_skips_live_files(good: Path, tmp_path: Path) -> None:
    data = good.read_bytes()
    old = tmp_path / "old.mcap.part"
    old.write_bytes(data[: len(data) // 2])
    stamp = time.time() - 60
    os.utime(old, (stamp, stamp))
    live = tmp_path / "live.mcap.part"
    live.write_bytes(data[: len(data) // 3])
    (tmp_path / "empty.mcap.part").write_bytes(b"")
    os.utime(tmp_path / "empty.mcap.part", (stamp, stamp))
    reports = salvage_leftovers(tmp_path)
    assert sorted(r.source.name for r in reports) == ["empty.mcap.part", "old.mcap.part"]
    assert (tmp_path / "old.mcap").exists()
    assert not old.exists()
    assert live.exists()
    assert not (tmp_path / "empty.mcap.part").exists()
    node = verify_with_node(tmp_path / "old.mcap")
    assert node["errors"] == []
    assert "salvage" in node["metadata"]
    assert salvage_leftovers(tmp_path / "missing") == []


def test_leftovers_in_the_background(good: Path, tmp_path: Path) -> None:
    data = good.read_bytes()
    part = tmp_path / "bg.mcap.part"
    part.write_bytes(data[: len(data) // 2])
    stamp = time.time() - 60
    os.utime(part, (stamp, stamp))
    done: list[list[SalvageReport]] = []
    thread = start_salvage_leftovers(tmp_path, done.append)
    thread.join(timeout=60)
    assert not thread.is_alive()
    assert [r.output for r in done[0]] == [tmp_path / "bg.mcap"]
    assert done[0][0].messages > 0


def test_salvage_cli_reports_recovery(good: Path, tmp_path: Path) -> None:
    data = good.read_bytes()
    part = tmp_path / "crash.mcap.part"
    part.write_bytes(data[: int(len(data) * 0.7)])
    result = run_cli("salvage", str(part))
    assert result.returncode == 0, result.stderr
    assert "recovered" in result.stdout
    assert "/telemetry" in result.stdout
    assert (tmp_path / "crash.mcap").exists()
    again = run_cli("salvage", str(tmp_path / "crash.mcap"))
    assert again.returncode == 0
    assert "already complete" in again.stdout


def test_fast_salvage_keeps_what_the_slow_rewrite_keeps(good: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    from groundstation.record.salvage import _rewrite

    data = good.read_bytes()
    part = tmp_path / "cut.mcap.part"
    part.write_bytes(data[: int(len(data) * 0.8)])
    slow = _rewrite(
        part, tmp_path / "slow.mcap", tmp_path / "slow.mcap.salvage-tmp", part.stat().st_size
    )
    fast = salvage(part, remove_part=False)
    assert fast.output == tmp_path / "cut.mcap"
    assert fast.topics == slow.topics
    assert (fast.start_ns, fast.end_ns) == (slow.start_ns, slow.end_ns)

    def content(path: Path) -> tuple[list[tuple[str, int, bytes]], dict[str, dict[str, str]], Any]:
        with path.open("rb") as f:
            reader = make_reader(f, validate_crcs=True)
            messages = sorted((c.topic, m.log_time, m.data) for _s, c, m in reader.iter_messages())
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
            attachments = [
                (a.name, a.log_time, json.loads(a.data)) for a in reader.iter_attachments()
            ]
        return messages, metadata, attachments

    fast_messages, fast_meta, fast_att = content(fast.output)
    slow_messages, slow_meta, slow_att = content(tmp_path / "slow.mcap")
    assert fast_messages == slow_messages
    assert fast_meta["session"] == slow_meta["session"]
    assert fast_meta["salvage"]["messages"] == str(fast.messages)
    assert [a[0] for a in fast_att] == ["overview.json"]
    assert fast_att[0][1] == fast.end_ns
    assert fast_att[0][2]["summary"] == slow_att[0][2]["summary"]
    assert fast_att[0][2]["telemetry"] == slow_att[0][2]["telemetry"]
    node = verify_with_node(fast.output)
    assert node["errors"] == []
    assert node["messages"] == fast.messages
