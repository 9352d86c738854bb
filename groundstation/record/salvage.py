"""Turn an unfinished or damaged recording (a killed, cut or corrupted ``.mcap``) into a valid one.

The fast path (every file this station writes): one ``_walk`` over the
records, which CRC-checks every chunk, skips a damaged record and goes on at
the next one that proves itself intact; the intact records are copied
verbatim (message indexes that do not match their chunk are rebuilt) and a
new summary, footer and magic are appended. Files with messages outside
chunks take the general path: ``StreamReader`` with CRC checks to the first
bad byte, re-written with a new ``Writer``. The ``overview.json`` attachment
is rebuilt from the recovered messages. Whether a file needs salvage is
decided by its trailing magic, never guessed from a reader's errors.

What is lost is reported (byte ranges, log times, messages per topic where
the file still says), the source is never changed, and a ``.part`` is
deleted only when nothing in it was damaged. The output is written as
``OUTPUT.salvage-tmp`` and renamed once complete and fsynced; a write error
(a full disk) removes it.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import struct
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any, Final, TypeVar

import msgspec
from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import CompressionType, IndexType, Writer

from groundstation import __version__ as STATION_VERSION
from groundstation.errors import RecordError
from groundstation.record._mcapfile import MAGIC, file_state, read_quick_summary
from groundstation.record._scan import RecordScan
from groundstation.record._walk import (
    OverviewFeed,
    Piece,
    WalkResult,
    message_index_records,
    walk,
)
from groundstation.record.overview import OVERVIEW_MEDIA_TYPE, OVERVIEW_NAME, OverviewBuilder
from groundstation.record.recorder import CHUNK_SIZE_BYTES, PART_SUFFIX

__all__ = [
    "TMP_SUFFIX",
    "LostRange",
    "SalvageReport",
    "needs_salvage",
    "salvage",
    "salvage_leftovers",
    "start_salvage_leftovers",
]

_log = logging.getLogger(__name__)
_NS: Final = 1_000_000_000
_RECORD_HEAD: Final = struct.Struct("<BQ")
_OVERVIEW_TOPICS: Final = frozenset({"/telemetry", "/link", "/params", "/log"})
TMP_SUFFIX: Final = ".salvage-tmp"
"""The output is written as ``OUTPUT.salvage-tmp`` and renamed when complete."""


@dataclass(frozen=True)
class LostRange:
    """A damaged stretch of the source that salvage skipped, and what it held.

    Attributes
    ----------
    start_byte, end_byte : int
        Its byte offsets in the source (end exclusive).
    reason : str
        One line: what was wrong.
    start_ns, end_ns : int or None
        Log times it held (see ``times_from``), None when unknown.
    times_from : str
        ``message indexes`` or ``chunk header`` (the damaged chunk's own),
        ``neighbouring chunks`` (the gap between the intact ones around it) or
        ``unknown``.
    topics : dict of str to int, or None
        Messages lost per topic, from the damaged chunk's message indexes;
        None when unknown.

    """

    start_byte: int
    end_byte: int
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None
    times_from: str = "unknown"
    topics: dict[str, int] | None = None

    def line(self, origin_ns: int) -> str:
        """One line for people; times as seconds from ``origin_ns`` and as UTC."""
        where = f"bytes {self.start_byte}-{self.end_byte} ({self.reason})"
        if self.start_ns is not None and self.end_ns is not None:
            when = (
                f"t = {(self.start_ns - origin_ns) / _NS:.3f} .. "
                f"{(self.end_ns - origin_ns) / _NS:.3f} s "
                f"({_utc(self.start_ns)} .. {_utc(self.end_ns)} UTC, from {self.times_from})"
            )
        else:
            when = "time unknown"
        if self.topics:
            counts = ", ".join(f"{topic} {n}" for topic, n in sorted(self.topics.items()))
        else:
            counts = "message counts unknown"
        return f"{where}: {when}; {counts}"


def _utc(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / _NS, UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


@dataclass(frozen=True)
class SalvageReport:
    """What salvage recovered from one file, and what it could not.

    Attributes
    ----------
    source : Path
        The unfinished (or damaged) file.
    output : Path or None
        The valid recording written (None when nothing could be written).
    was_complete : bool
        The source already had its footer (then it is only renamed or left alone).
    messages : int
        Messages recovered.
    topics : dict of str to int
        Messages recovered per topic.
    start_ns, end_ns : int
        Log time of the first and last recovered message.
    bytes_read, bytes_total : int
        Bytes of the source that read intact (copied), and its size.
    stop_reason : str or None
        Why reading ended early (the crash point, or the first damage), one line.
    source_removed : bool
        The ``.part`` was deleted: only after a salvage that skipped no damaged
        byte (a killed recording's cut tail is not damage: it never reached the disk).
    lost : tuple of LostRange
        The damaged stretches skipped (the source is then always kept).
    lost_topics : dict of str to int, or None
        Messages lost per topic in all, where known: from the damaged chunks'
        message indexes, or from the source's own statistics (a complete file).
    lost_counts_from : str
        Where ``lost_topics`` comes from, or ``unknown``.
    repaired : tuple of str
        Faults fixed without losing a message (rebuilt message indexes, wrong chunk times).

    """

    source: Path
    output: Path | None
    was_complete: bool
    messages: int
    topics: dict[str, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    bytes_read: int = 0
    bytes_total: int = 0
    stop_reason: str | None = None
    source_removed: bool = False
    lost: tuple[LostRange, ...] = ()
    lost_topics: dict[str, int] | None = None
    lost_counts_from: str = "unknown"
    repaired: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        """Recovered time span (s)."""
        return (self.end_ns - self.start_ns) / _NS if self.end_ns > self.start_ns else 0.0

    @property
    def damaged(self) -> bool:
        """Damaged data was skipped (the source is kept)."""
        return bool(self.lost)

    def line(self) -> str:
        """One line for people."""
        if self.was_complete:
            return f"{self.source}: already complete; now {self.output}"
        share = 100.0 * self.bytes_read / self.bytes_total if self.bytes_total else 0.0
        return (
            f"{self.source}: recovered {self.messages} messages, {self.duration_s:.1f} s "
            f"({share:.1f} % of {self.bytes_total} bytes) -> {self.output}"
        )

    def loss_lines(self) -> list[str]:
        """What was lost, one line per damaged range, then the totals and where the source is."""
        if not self.lost:
            return []
        known = [r.start_ns for r in self.lost if r.start_ns is not None]
        origin = min([self.start_ns, *known]) if self.messages else min(known, default=0)
        lines = [f"lost: {r.line(origin)}" for r in self.lost]
        if self.lost_topics:
            total = sum(self.lost_topics.values())
            per_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.lost_topics.items()))
            lines.append(
                f"lost in all: {total} messages ({per_topic}; from {self.lost_counts_from})"
            )
        else:
            lines.append("lost in all: message counts unknown")
        lines.append(
            f"the damaged source is kept: {self.source} (remove it when you no longer need it)"
        )
        return lines


def needs_salvage(path: str | os.PathLike[str]) -> bool:
    """True when the file starts like MCAP but has no footer and trailing magic.

    Parameters
    ----------
    path : path
        Any file.

    Returns
    -------
    bool
        False for complete, empty or non-MCAP files.

    """
    return file_state(Path(path)).kind == "unfinished"


def _default_output(source: Path) -> Path:
    if source.name.endswith(".mcap" + PART_SUFFIX):
        return source.with_name(source.name[: -len(PART_SUFFIX)])
    stem = source.name.removesuffix(".mcap")
    return source.with_name(f"{stem}.salvaged.mcap")


def salvage(
    path: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    overwrite: bool = False,
    remove_part: bool = True,
    force: bool = False,
) -> SalvageReport:
    """Rewrite every intact part of an unfinished or damaged recording as a valid MCAP file.

    Damaged records (a chunk failing its CRC, its decompression or its record
    lengths; a record header that makes no sense) are skipped and reading
    goes on at the next intact record; the report lists what was lost. The
    source is never changed; a ``.part`` is deleted only when nothing in it
    was damaged (then the output holds everything it held).

    Parameters
    ----------
    path : path
        ``NAME.mcap.part`` or any MCAP file without its footer.
    output : path, optional
        Default: ``NAME.mcap`` for a ``.part``, else ``NAME.salvaged.mcap``.
    overwrite : bool
        Replace an existing output.
    remove_part : bool
        Delete an undamaged ``.part`` source once its content is safely in the output.
    force : bool
        Rewrite a file even when it is complete (a damaged data section).

    Returns
    -------
    SalvageReport
        How much was recovered, and what was lost.

    Raises
    ------
    RecordError
        One line: missing, not MCAP, the output exists, or it cannot be
        written (a full disk: nothing is left behind).

    """
    source = Path(path)
    try:
        state = file_state(source)
    except OSError as exc:
        msg = f"{source}: cannot read ({exc.strerror or exc})"
        raise RecordError(msg) from None
    target = Path(output) if output is not None else _default_output(source)
    if state.kind == "not_mcap":
        msg = f"{source}: not an MCAP file (no MCAP magic at the start)"
        raise RecordError(msg)
    if target.exists() and not overwrite:
        msg = f"{target} already exists (pass another output or overwrite)"
        raise RecordError(msg)
    if state.kind == "complete" and not force:
        # Finished but not renamed (a crash between finish and rename): rename only.
        if source.name.endswith(PART_SUFFIX):
            try:
                os.replace(source, target)
            except OSError as exc:
                msg = f"cannot rename {source} to {target}: {exc.strerror or exc}"
                raise RecordError(msg) from None
            return SalvageReport(source, target, True, 0, bytes_total=state.size)
        return SalvageReport(source, source, True, 0, bytes_total=state.size)
    if state.kind == "empty":
        removed = remove_part and source.name.endswith(PART_SUFFIX)
        if removed:
            source.unlink()
        return SalvageReport(
            source,
            None,
            False,
            0,
            stop_reason="empty file: nothing was recorded",
            source_removed=removed,
        )
    tmp = target.with_name(target.name + TMP_SUFFIX)
    try:
        report = _copy_intact(source, target, tmp, state.size) or _rewrite(
            source, target, tmp, state.size
        )
    except OSError as exc:
        # A full disk (or any write error): nothing half-written stays behind.
        with contextlib.suppress(OSError):
            tmp.unlink()
        what = exc.strerror or str(exc)
        msg = f"cannot write {target}: {what}; nothing written, {source} is unchanged"
        raise RecordError(msg) from None
    if state.kind == "complete":
        report = _lost_from_statistics(source, report)
    removed = False
    if remove_part and source.name.endswith(PART_SUFFIX) and not report.damaged:
        source.unlink()
        removed = True
    _log.info("%s", report.line())
    for line in report.loss_lines():
        _log.info("%s", line)
    return replace(report, source_removed=removed)


def _lost_from_statistics(source: Path, report: SalvageReport) -> SalvageReport:
    """A complete file's own statistics say exactly how many messages per topic were lost."""
    if not report.damaged or report.lost_counts_from == "message indexes":
        return report
    try:
        with source.open("rb") as f:
            summary = read_quick_summary(f)
    except (OSError, ValueError, McapError):
        return report
    stats = summary.statistics
    if stats is None:
        return report
    lost: dict[str, int] = {}
    for channel_id, n in stats.channel_message_counts.items():
        channel = summary.channels.get(channel_id)
        topic = channel.topic if channel is not None else f"channel {channel_id}"
        missing = n - report.topics.get(topic, 0)
        if missing > 0:
            lost[topic] = lost.get(topic, 0) + missing
    return replace(report, lost_topics=lost, lost_counts_from="the source's statistics")


def _end(builder: RecordBuilder) -> bytes:
    data: bytes = builder.end()  # type: ignore[no-untyped-call]  # mcap 1.6 leaves it unannotated
    return data


class _Out:
    """The output file and its write position."""

    def __init__(self, f: IO[bytes]) -> None:
        self.f = f
        self.offset = 0

    def write(self, data: bytes) -> int:
        start = self.offset
        self.f.write(data)
        self.offset += len(data)
        return start


def _topic_counts(found: WalkResult, counts: dict[int, int]) -> dict[str, int]:
    topics: dict[str, int] = {}
    for channel_id, n in counts.items():
        channel = found.channels.get(channel_id)
        topic = channel.topic if channel is not None else f"channel {channel_id}"
        topics[topic] = topics.get(topic, 0) + n
    return topics


def _copy_intact(source: Path, target: Path, tmp: Path, size: int) -> SalvageReport | None:
    """Salvage by copying the intact records verbatim and appending a new summary.

    The intact chunks are neither decompressed into messages for a new Writer
    nor compressed again, so this runs at the speed of the walk (10x the
    rewrite). Damaged ranges are left out; chunk, metadata and attachment
    offsets are moved to where their records land in the output. Returns None
    for files it cannot handle (messages outside chunks), which then go
    through ``_rewrite``.
    """
    feed = OverviewFeed()
    with source.open("rb") as f_in:
        found = walk(f_in, size, on_message=feed)
        if found.unchunked:
            return None
        moved: list[tuple[int, int, int]] = []  # (source start, source end, output start)
        chunk_indexes: list[ChunkIndex] = []
        with tmp.open("wb") as f_out:
            out = _Out(f_out)
            out.write(MAGIC)
            builder = RecordBuilder()
            if found.header is None:
                # The header itself was damaged: a reader needs one first.
                Header("", f"groundstation/{STATION_VERSION} salvage").write(builder)
                out.write(_end(builder))
            for piece in found.pieces:
                at = out.offset
                index = _copy_piece(f_in, out, piece, source)
                moved.append((piece.start, piece.end, at))
                if index is not None:
                    chunk_indexes.append(index)

            def where(offset: int) -> int:
                for start, end, at in moved:
                    if start <= offset < end:
                        return at + offset - start
                msg = f"no intact record at byte {offset}"
                raise AssertionError(msg)

            metadata_indexes = [
                replace_index(index, where(index.offset)) for index, _ in found.metadata
            ]
            attachment_indexes = [
                replace_index(index, where(index.offset))
                for index, a in found.attachments
                if a.name != OVERVIEW_NAME
            ]
            bytes_read = sum(end - start for start, end, _ in moved)
            # The rebuilt overview replaces the source's: it was not copied as an index.
            _write_summary(
                out,
                found,
                feed,
                source,
                size,
                chunk_indexes=chunk_indexes,
                metadata_indexes=metadata_indexes,
                attachment_indexes=attachment_indexes,
                bytes_read=bytes_read,
            )
            f_out.flush()
            os.fsync(f_out.fileno())
    os.replace(tmp, target)
    lost, lost_topics, counts_from = _lost(found)
    return SalvageReport(
        source=source,
        output=target,
        was_complete=False,
        messages=found.messages,
        topics=_topic_counts(found, found.counts),
        start_ns=found.start_ns,
        end_ns=found.end_ns,
        bytes_read=bytes_read,
        bytes_total=size,
        stop_reason=None if found.data_end_seen and not lost else found.stop_reason,
        lost=lost,
        lost_topics=lost_topics,
        lost_counts_from=counts_from,
        repaired=tuple(found.repaired),
    )


def _lost(found: WalkResult) -> tuple[tuple[LostRange, ...], dict[str, int] | None, str]:
    """The walk's damage as lost ranges; the lost messages per topic when all of them are known."""
    lost = tuple(
        LostRange(
            d.start,
            d.end,
            d.reason,
            d.start_ns,
            d.end_ns,
            d.times_from,
            None if d.counts is None else _topic_counts(found, d.counts),
        )
        for d in found.damage
    )
    if not lost or any(r.topics is None for r in lost):
        return lost, None, "unknown"
    lost_topics: dict[str, int] = {}
    for r in lost:
        for topic, n in (r.topics or {}).items():
            lost_topics[topic] = lost_topics.get(topic, 0) + n
    return lost, lost_topics, "message indexes"


def _copy_piece(f_in: IO[bytes], out: _Out, piece: Piece, source: Path) -> ChunkIndex | None:
    """Copy one intact piece; for a chunk, its index as it now lies in the output."""
    at = out.offset
    f_in.seek(piece.start)
    remaining = piece.end - piece.start
    if piece.fixed_length is not None:
        # The chunk's header with its true length; the rest as it is.
        out.write(_RECORD_HEAD.pack(Opcode.CHUNK, piece.fixed_length))
        f_in.seek(piece.start + _RECORD_HEAD.size)
        remaining -= _RECORD_HEAD.size
    while remaining:
        block = f_in.read(min(remaining, 1 << 20))
        if not block:
            msg = f"{source} changed while it was salvaged"
            raise RecordError(msg)
        out.write(block)
        remaining -= len(block)
    if piece.chunk is None:
        return None
    index = copy.copy(piece.chunk)
    shift = at - piece.start
    index.chunk_start_offset = piece.chunk.chunk_start_offset + shift
    index.message_index_offsets = {
        ch: offset + shift for ch, offset in piece.chunk.message_index_offsets.items()
    }
    if piece.index_entries is not None:
        index.message_index_offsets = {}
        first = out.offset
        for ch, record in message_index_records(piece.index_entries).items():
            index.message_index_offsets[ch] = out.write(record)
        index.message_index_length = out.offset - first
    return index


_Index = TypeVar("_Index", MetadataIndex, AttachmentIndex)


def replace_index(index: _Index, offset: int) -> _Index:
    """A copy of a metadata or attachment index pointing at ``offset``."""
    moved = copy.copy(index)
    moved.offset = offset
    return moved


def _write_summary(
    out: _Out,
    found: WalkResult,
    feed: OverviewFeed,
    source: Path,
    size: int,
    *,
    chunk_indexes: list[ChunkIndex],
    metadata_indexes: list[MetadataIndex],
    attachment_indexes: list[AttachmentIndex],
    bytes_read: int,
) -> None:
    """Append metadata, the rebuilt overview, DataEnd, the summary, footer and magic."""
    builder = RecordBuilder()

    def emit() -> int:
        return out.write(_end(builder))

    if found.messages:
        overview = msgspec.json.encode(feed.builder.build(rebuilt=True))
        now = time.time_ns()
        end_ns = found.end_ns
        Attachment(
            create_time=now,
            log_time=end_ns,
            name=OVERVIEW_NAME,
            media_type=OVERVIEW_MEDIA_TYPE,
            data=overview,
        ).write(builder)
        length = builder.count
        start = emit()
        attachment_indexes.append(
            AttachmentIndex(
                offset=start,
                length=length,
                log_time=end_ns,
                create_time=now,
                data_size=len(overview),
                name=OVERVIEW_NAME,
                media_type=OVERVIEW_MEDIA_TYPE,
            )
        )
    library = found.header.library if found.header is not None else ""
    Metadata(
        "salvage",
        {
            "source": source.name,
            "source_library": library,
            "messages": str(found.messages),
            "bytes_read": str(bytes_read),
            "bytes_total": str(size),
            "stop_reason": found.stop_reason or "",
            "damaged_ranges": ";".join(f"{d.start}-{d.end}" for d in found.damage),
            "salvaged_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        },
    ).write(builder)
    length = builder.count
    metadata_indexes.append(MetadataIndex(offset=emit(), length=length, name="salvage"))
    DataEnd(0).write(builder)
    emit()

    summary_start = out.offset
    groups: list[SummaryOffset] = []

    def group(opcode: Opcode, records: list[Any]) -> None:
        start = builder.count
        for record in records:
            record.write(builder)
        groups.append(
            SummaryOffset(
                group_opcode=opcode,
                group_start=summary_start + start,
                group_length=builder.count - start,
            )
        )

    group(Opcode.SCHEMA, list(found.schemas.values()))
    group(Opcode.CHANNEL, list(found.channels.values()))
    group(
        Opcode.STATISTICS,
        [
            Statistics(
                message_count=found.messages,
                schema_count=len(found.schemas),
                channel_count=len(found.channels),
                attachment_count=len(attachment_indexes),
                metadata_count=len(metadata_indexes),
                chunk_count=len(chunk_indexes),
                message_start_time=found.start_ns,
                message_end_time=found.end_ns,
                channel_message_counts=dict(found.counts),
            )
        ],
    )
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    group(Opcode.ATTACHMENT_INDEX, attachment_indexes)
    group(Opcode.METADATA_INDEX, metadata_indexes)
    summary_offset_start = summary_start + builder.count
    for summary_offset in groups:
        summary_offset.write(builder)
    summary = _end(builder)
    # The footer's CRC covers the summary and the footer's own first fields (MCAP spec).
    crc = zlib.crc32(summary)
    crc = zlib.crc32(
        struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start), crc
    )
    out.write(summary)
    Footer(
        summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
    ).write(builder)
    out.write(_end(builder))
    out.write(MAGIC)


def _rewrite(  # noqa: PLR0912, PLR0915  (one branch per record kind, read top to bottom)
    source: Path, target: Path, tmp: Path, size: int
) -> SalvageReport:
    """Salvage through ``StreamReader`` and a new ``Writer``: files with messages outside chunks.

    It stops at the first bad byte (such files have no chunk boundaries to
    resynchronise on); what follows is reported as lost.
    """
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    topics_by_new: dict[int, Channel] = {}
    counts: dict[str, int] = {}
    start = end = 0
    messages = 0
    builder = OverviewBuilder()
    library = ""
    with source.open("rb") as f_in, tmp.open("wb") as f_out:
        writer = Writer(
            f_out,
            chunk_size=CHUNK_SIZE_BYTES,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
        )
        scan = RecordScan(f_in, size)
        started = False
        for record in scan:
            if isinstance(record, Header):
                library = record.library
                writer.start(
                    profile=record.profile, library=f"groundstation/{STATION_VERSION} salvage"
                )
                started = True
                continue
            if not started:
                writer.start(profile="", library=f"groundstation/{STATION_VERSION} salvage")
                started = True
            if isinstance(record, Message):
                new_id = channel_map.get(record.channel_id)
                if new_id is None:
                    continue
                writer.add_message(
                    new_id, record.log_time, record.data, record.publish_time, record.sequence
                )
                messages += 1
                channel = topics_by_new[new_id]
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                t = record.log_time
                start = t if messages == 1 or t < start else start
                end = max(end, t)
                if channel.topic in _OVERVIEW_TOPICS and channel.message_encoding == "json":
                    try:
                        data = msgspec.json.decode(record.data)
                        if isinstance(data, dict):
                            builder.feed(channel.topic, t, data)
                    except (msgspec.DecodeError, KeyError, TypeError, ValueError):
                        pass
            elif isinstance(record, Schema):
                if record.id not in schema_map:
                    schema_map[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data
                    )
            elif isinstance(record, Channel):
                if record.id not in channel_map:
                    new_id = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schema_map.get(record.schema_id, 0),
                        record.metadata,
                    )
                    channel_map[record.id] = new_id
                    topics_by_new[new_id] = record
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, record.metadata)
            elif isinstance(record, Attachment) and record.name != OVERVIEW_NAME:
                writer.add_attachment(
                    record.create_time,
                    record.log_time,
                    record.name,
                    record.media_type,
                    record.data,
                )
        if not started:
            writer.start(profile="", library=f"groundstation/{STATION_VERSION} salvage")
        if messages:
            overview = builder.build(rebuilt=True)
            writer.add_attachment(
                time.time_ns(),
                overview.t_end_ns,
                OVERVIEW_NAME,
                OVERVIEW_MEDIA_TYPE,
                msgspec.json.encode(overview),
            )
        writer.add_metadata(
            "salvage",
            {
                "source": source.name,
                "source_library": library,
                "messages": str(messages),
                "bytes_read": str(scan.good_bytes),
                "bytes_total": str(size),
                "stop_reason": scan.stop_reason or "",
                "salvaged_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            },
        )
        writer.finish()  # type: ignore[no-untyped-call]  # mcap 1.6 leaves it unannotated
        f_out.flush()
        os.fsync(f_out.fileno())
    os.replace(tmp, target)
    lost: tuple[LostRange, ...] = ()
    if scan.damaged:
        reason = scan.stop_reason or "bad data"
        lost = (LostRange(scan.good_bytes, size, reason, end or None, None, "unknown"),)
    return SalvageReport(
        source=source,
        output=target,
        was_complete=False,
        messages=messages,
        topics=counts,
        start_ns=start,
        end_ns=end,
        bytes_read=scan.good_bytes,
        bytes_total=size,
        stop_reason=scan.stop_reason,
        lost=lost,
    )


def salvage_leftovers(
    directory: str | os.PathLike[str], *, min_age_s: float = 5.0
) -> list[SalvageReport]:
    """Salvage every ``*.mcap.part`` in a directory (for the station at start-up).

    A leftover whose salvage fails is logged and kept; the others are
    replaced by their ``.mcap`` (a damaged one is kept beside it, and left
    alone at the next start). A ``.part`` modified in the last
    ``min_age_s`` is skipped: a running recorder flushes every second, so it
    belongs to a live recording (another station process).

    Parameters
    ----------
    directory : path
        The recordings directory; a missing one has no leftovers.
    min_age_s : float
        Only files at least this old (since their last write) are salvaged.

    Returns
    -------
    list of SalvageReport
        One per leftover salvaged.

    """
    folder = Path(directory)
    if not folder.is_dir():
        return []
    reports: list[SalvageReport] = []
    now = time.time()
    for part in sorted(folder.glob("*.mcap" + PART_SUFFIX)):
        try:
            if now - part.stat().st_mtime < min_age_s:
                _log.info(
                    "%s is being written (modified %.1f s ago): left alone",
                    part,
                    now - part.stat().st_mtime,
                )
                continue
            done = _default_output(part)
            if done.exists() and file_state(done).kind == "complete":
                # Salvaged before, and kept because it was damaged: the user's to remove.
                _log.info("%s was salvaged into %s before (damaged: kept)", part, done)
                continue
            reports.append(salvage(part))
        except (RecordError, OSError) as exc:
            _log.warning("leftover %s not salvaged: %s", part, exc)
    return reports


def start_salvage_leftovers(
    directory: str | os.PathLike[str],
    on_done: Callable[[list[SalvageReport]], None] | None = None,
) -> threading.Thread:
    """Salvage leftovers in a background thread, so that the station starts at once.

    Salvage rewrites every message (about 2 minutes for an hour at 500 Hz on
    an idle core); the leftovers stay ``.part`` until theirs is done, so an
    interrupted salvage is simply redone at the next start.

    Parameters
    ----------
    directory : path
        The recordings directory.
    on_done : callable, optional
        Called from the thread with the reports.

    Returns
    -------
    threading.Thread
        Started, daemon (it never holds up the station's exit).

    """

    def run() -> None:
        reports = salvage_leftovers(directory)
        for report in reports:
            _log.info("%s", report.line())
            for line in report.loss_lines():
                _log.warning("leftover %s", line)
        if on_done is not None:
            on_done(reports)

    thread = threading.Thread(target=run, name="salvage-leftovers", daemon=True)
    thread.start()
    return thread
