"""Turn an unfinished recording (``NAME.mcap.part``, a killed or truncated file) into a valid one.

The method measured in MCAP-NOTES.md: read the records sequentially with CRC
checks until the first bad byte, and write the schemas, channels, messages,
metadata and attachments again with a new ``Writer`` (which adds the footer,
summary and indexes). The ``overview.json`` attachment is rebuilt from the
recovered messages. Whether a file needs it is decided by its trailing magic,
never guessed from a reader's errors.
"""

from __future__ import annotations

import logging
import os
import struct
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any, Final

import msgspec
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import CompressionType, IndexType, Writer

from groundstation import __version__ as STATION_VERSION
from groundstation.errors import RecordError
from groundstation.record._mcapfile import MAGIC, file_state
from groundstation.record._scan import RecordScan
from groundstation.record._walk import OverviewFeed, WalkResult, walk
from groundstation.record.overview import OVERVIEW_MEDIA_TYPE, OVERVIEW_NAME, OverviewBuilder
from groundstation.record.recorder import CHUNK_SIZE_BYTES, PART_SUFFIX

__all__ = [
    "SalvageReport",
    "needs_salvage",
    "salvage",
    "salvage_leftovers",
    "start_salvage_leftovers",
]

_log = logging.getLogger(__name__)
_NS: Final = 1_000_000_000
_OVERVIEW_TOPICS: Final = frozenset({"/telemetry", "/link", "/params", "/log"})


@dataclass(frozen=True)
class SalvageReport:
    """What salvage recovered from one file.

    Attributes
    ----------
    source : Path
        The unfinished file.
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
        Bytes of the source that read intact, and its size.
    stop_reason : str or None
        Why reading stopped (the crash point), one line.
    source_removed : bool
        The ``.part`` was deleted after a successful salvage.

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

    @property
    def duration_s(self) -> float:
        """Recovered time span (s)."""
        return (self.end_ns - self.start_ns) / _NS if self.end_ns > self.start_ns else 0.0

    def line(self) -> str:
        """One line for people."""
        if self.was_complete:
            return f"{self.source}: already complete; now {self.output}"
        share = 100.0 * self.bytes_read / self.bytes_total if self.bytes_total else 0.0
        return (
            f"{self.source}: recovered {self.messages} messages, {self.duration_s:.1f} s "
            f"({share:.1f} % of {self.bytes_total} bytes) -> {self.output}"
        )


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
    """Rewrite the readable part of an unfinished recording as a valid MCAP file.

    Parameters
    ----------
    path : path
        ``NAME.mcap.part`` or any MCAP file without its footer.
    output : path, optional
        Default: ``NAME.mcap`` for a ``.part``, else ``NAME.salvaged.mcap``.
    overwrite : bool
        Replace an existing output.
    remove_part : bool
        Delete a ``.part`` source once its content is safely in the output.
    force : bool
        Rewrite a file even when it is complete (a damaged data section).

    Returns
    -------
    SalvageReport
        How much was recovered.

    Raises
    ------
    RecordError
        One line: missing, not MCAP, or the output exists or cannot be written.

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
            os.replace(source, target)
            return SalvageReport(source, target, True, 0, bytes_total=state.size)
        return SalvageReport(source, source, True, 0, bytes_total=state.size)
    if state.kind == "empty":
        if remove_part and source.name.endswith(PART_SUFFIX):
            source.unlink()
        return SalvageReport(
            source,
            None,
            False,
            0,
            stop_reason="empty file: nothing was recorded",
            source_removed=remove_part and source.name.endswith(PART_SUFFIX),
        )
    report = _append_summary(source, target, state.size) or _rewrite(source, target, state.size)
    removed = False
    if remove_part and source.name.endswith(PART_SUFFIX):
        source.unlink()
        removed = True
    _log.info("%s", report.line())
    return SalvageReport(**{**report.__dict__, "source_removed": removed})


def _end(builder: RecordBuilder) -> bytes:
    data: bytes = builder.end()  # type: ignore[no-untyped-call]  # mcap 1.6 leaves it unannotated
    return data


def _append_summary(source: Path, target: Path, size: int) -> SalvageReport | None:
    """Salvage by copying the intact data section verbatim and appending a new summary.

    The chunks are neither decompressed into messages for a new Writer nor
    compressed again, so this runs at the speed of the walk (10x the
    rewrite). Returns None for files it cannot handle (messages outside
    chunks), which then go through ``_rewrite``.
    """
    feed = OverviewFeed()
    with source.open("rb") as f_in:
        found = walk(f_in, size, on_message=feed)
        if found.unchunked or found.needs_rewrite or found.header is None:
            return None
        tmp = target.with_name(target.name + ".salvage-tmp")
        with tmp.open("wb") as f_out:
            f_in.seek(0)
            remaining = found.good_end
            while remaining:
                block = f_in.read(min(remaining, 1 << 20))
                f_out.write(block)
                remaining -= len(block)
            _write_summary(f_out, found, feed, source, size)
            f_out.flush()
            os.fsync(f_out.fileno())
    os.replace(tmp, target)
    topics: dict[str, int] = {}
    for channel_id, n in found.counts.items():
        channel = found.channels.get(channel_id)
        if channel is not None:
            topics[channel.topic] = topics.get(channel.topic, 0) + n
    return SalvageReport(
        source=source,
        output=target,
        was_complete=False,
        messages=found.messages,
        topics=topics,
        start_ns=found.start_ns,
        end_ns=found.end_ns,
        bytes_read=found.good_end,
        bytes_total=size,
        stop_reason=None if found.data_end_seen else found.stop_reason,
    )


def _write_summary(  # noqa: PLR0915  (the summary's records in file order, top to bottom)
    out: IO[bytes], found: WalkResult, feed: OverviewFeed, source: Path, size: int
) -> None:
    """Append metadata, the rebuilt overview, DataEnd, the summary, footer and magic."""
    builder = RecordBuilder()
    offset = found.good_end
    metadata_indexes = [index for index, _ in found.metadata]
    attachment_indexes = [index for index, a in found.attachments if a.name != OVERVIEW_NAME]

    def emit() -> int:
        nonlocal offset
        data = _end(builder)
        out.write(data)
        start = offset
        offset += len(data)
        return start

    if found.reindex is not None:
        chunk_index, entries = found.reindex
        start = offset
        for channel_id, records in entries.items():
            chunk_index.message_index_offsets[channel_id] = offset + builder.count
            MessageIndex(channel_id=channel_id, records=records).write(builder)
        chunk_index.message_index_length = builder.count
        emit()
        assert offset - start == chunk_index.message_index_length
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
            "bytes_read": str(found.good_end),
            "bytes_total": str(size),
            "stop_reason": found.stop_reason or "",
            "salvaged_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        },
    ).write(builder)
    length = builder.count
    metadata_indexes.append(MetadataIndex(offset=emit(), length=length, name="salvage"))
    DataEnd(0).write(builder)
    emit()

    summary_start = offset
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
                chunk_count=len(found.chunk_indexes),
                message_start_time=found.start_ns,
                message_end_time=found.end_ns,
                channel_message_counts=dict(found.counts),
            )
        ],
    )
    group(Opcode.CHUNK_INDEX, found.chunk_indexes)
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
    source: Path, target: Path, size: int
) -> SalvageReport:
    tmp = target.with_name(target.name + ".salvage-tmp")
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
    )


def salvage_leftovers(
    directory: str | os.PathLike[str], *, min_age_s: float = 5.0
) -> list[SalvageReport]:
    """Salvage every ``*.mcap.part`` in a directory (for the station at start-up).

    A leftover whose salvage fails is logged and kept; the others are
    replaced by their ``.mcap``. A ``.part`` modified in the last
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
        if on_done is not None:
            on_done(reports)

    thread = threading.Thread(target=run, name="salvage-leftovers", daemon=True)
    thread.start()
    return thread
