"""Low-level MCAP file checks: magic at both ends, and a summary read without chunk indexes.

An unfinished file (the recorder was killed) has no footer and no trailing
magic; the mcap library then fails late and misleadingly (MCAP-NOTES.md), so
the state of a file is decided here from its bytes, before any reader runs.

The summary of a finished file is read through its summary offsets, group by
group, skipping the chunk indexes (the biggest part on long recordings): the
schemas, channels, statistics, attachment and metadata indexes are all an
overview needs.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Final, Literal

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    Footer,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = [
    "MAGIC",
    "ChunkSpan",
    "FileState",
    "QuickSummary",
    "chunk_messages",
    "decompress_chunk",
    "file_state",
    "read_attachment",
    "read_chunk",
    "read_chunk_spans",
    "read_metadata",
    "read_quick_summary",
]

MAGIC: Final = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_FOOTER_SIZE: Final = 1 + 8 + 8 + 8 + 4
_RECORD_HEADER: Final = struct.Struct("<BQ")

FileKind = Literal["complete", "unfinished", "empty", "not_mcap"]


@dataclass(frozen=True, slots=True)
class FileState:
    """What the bytes of a file say it is.

    Attributes
    ----------
    kind
        ``complete`` (magic at both ends), ``unfinished`` (leading magic only:
        killed or truncated), ``empty`` (0 bytes) or ``not_mcap``.
    size
        File size in bytes.

    """

    kind: FileKind
    size: int


def file_state(path: Path) -> FileState:
    """Classify a file by its leading and trailing magic.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    FileState
        Its kind and size.

    Raises
    ------
    OSError
        When it cannot be read.

    """
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
        f.seek(0, io.SEEK_END)
        size = f.tell()
        if size == 0:
            return FileState("empty", 0)
        if head != MAGIC:
            return FileState("not_mcap", size)
        if size < 2 * len(MAGIC) + _FOOTER_SIZE:
            return FileState("unfinished", size)
        f.seek(-len(MAGIC), io.SEEK_END)
        tail = f.read(len(MAGIC))
        if tail != MAGIC:
            return FileState("unfinished", size)
        f.seek(-(len(MAGIC) + _FOOTER_SIZE), io.SEEK_END)
        if f.read(1) != bytes([Opcode.FOOTER]):
            return FileState("unfinished", size)
    return FileState("complete", size)


@dataclass
class QuickSummary:
    """The summary groups a review needs (no chunk indexes)."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    attachment_indexes: list[AttachmentIndex] = field(default_factory=list)
    metadata_indexes: list[MetadataIndex] = field(default_factory=list)
    has_summary: bool = False
    chunk_index_group: tuple[int, int] | None = None
    """Offset and length of the chunk index group, read later by ``read_chunk_spans``."""


def _records(data: bytes) -> list[tuple[int, ReadDataStream]]:
    out: list[tuple[int, ReadDataStream]] = []
    pos = 0
    while pos + _RECORD_HEADER.size <= len(data):
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        pos += _RECORD_HEADER.size
        body = data[pos : pos + length]
        if len(body) != length:
            msg = "summary record runs past its group"
            raise ValueError(msg)
        out.append((opcode, ReadDataStream(io.BytesIO(body))))
        pos += length
    return out


def _collect(summary: QuickSummary, opcode: int, stream: ReadDataStream) -> None:
    if opcode == Opcode.SCHEMA:
        schema = Schema.read(stream)
        summary.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = Channel.read(stream)
        summary.channels[channel.id] = channel
    elif opcode == Opcode.STATISTICS:
        summary.statistics = Statistics.read(stream)
    elif opcode == Opcode.ATTACHMENT_INDEX:
        summary.attachment_indexes.append(AttachmentIndex.read(stream))
    elif opcode == Opcode.METADATA_INDEX:
        summary.metadata_indexes.append(MetadataIndex.read(stream))


_WANTED: Final = frozenset(
    {
        Opcode.SCHEMA,
        Opcode.CHANNEL,
        Opcode.STATISTICS,
        Opcode.ATTACHMENT_INDEX,
        Opcode.METADATA_INDEX,
    }
)


def read_quick_summary(f: IO[bytes]) -> QuickSummary:
    """Read the summary of a complete file, skipping chunk and message indexes.

    Parameters
    ----------
    f : binary file
        A seekable complete MCAP file (see ``file_state``).

    Returns
    -------
    QuickSummary
        ``has_summary`` is False when the writer wrote none.

    Raises
    ------
    ValueError, mcap.exceptions.McapError
        When the footer or summary is corrupt.

    """
    f.seek(-(len(MAGIC) + _FOOTER_SIZE), io.SEEK_END)
    footer_pos = f.tell()
    raw = f.read(_FOOTER_SIZE)
    opcode, _length = _RECORD_HEADER.unpack_from(raw, 0)
    if opcode != Opcode.FOOTER:
        msg = "no footer record before the trailing magic"
        raise ValueError(msg)
    footer = Footer.read(ReadDataStream(io.BytesIO(raw[_RECORD_HEADER.size :])))
    summary = QuickSummary()
    if footer.summary_start == 0:
        return summary
    summary.has_summary = True
    if footer.summary_offset_start:
        f.seek(footer.summary_offset_start)
        offsets_data = f.read(footer_pos - footer.summary_offset_start)
        groups = [
            SummaryOffset.read(stream)
            for code, stream in _records(offsets_data)
            if code == Opcode.SUMMARY_OFFSET
        ]
        for group in groups:
            if group.group_opcode == Opcode.CHUNK_INDEX:
                summary.chunk_index_group = (group.group_start, group.group_length)
            if group.group_opcode not in _WANTED:
                continue
            f.seek(group.group_start)
            for code, stream in _records(f.read(group.group_length)):
                _collect(summary, code, stream)
        return summary
    # No summary offsets: read the whole summary section.
    f.seek(footer.summary_start)
    for code, stream in _records(f.read(footer_pos - footer.summary_start)):
        _collect(summary, code, stream)
    return summary


def _read_record_at(f: IO[bytes], offset: int, expected: int) -> ReadDataStream:
    f.seek(offset)
    opcode, length = _RECORD_HEADER.unpack(f.read(_RECORD_HEADER.size))
    if opcode != expected:
        msg = f"expected record opcode {expected} at offset {offset}, found {opcode}"
        raise ValueError(msg)
    return ReadDataStream(io.BytesIO(f.read(length)))


def read_attachment(f: IO[bytes], index: AttachmentIndex) -> Attachment:
    """Read one attachment through its index entry."""
    record: Attachment = Attachment.read(_read_record_at(f, index.offset, Opcode.ATTACHMENT))
    return record


def read_metadata(f: IO[bytes], index: MetadataIndex) -> Metadata:
    """Read one metadata record through its index entry."""
    record: Metadata = Metadata.read(_read_record_at(f, index.offset, Opcode.METADATA))
    return record


_CHUNK_INDEX_HEAD: Final = struct.Struct("<QQQQ")


@dataclass(frozen=True, slots=True)
class ChunkSpan:
    """Where a chunk is and which log times it holds (the head of its ChunkIndex record)."""

    start_ns: int
    end_ns: int
    offset: int
    length: int


def read_chunk_spans(f: IO[bytes], group: tuple[int, int]) -> list[ChunkSpan]:
    """Parse the chunk index group, keeping only the time span and position of each chunk.

    ``mcap.records.ChunkIndex.read`` builds every per-channel message index
    offset and takes ~0.3 s for an hour's 3600 chunks; the first four fields,
    unpacked in one call, are all a time-window read needs.

    Parameters
    ----------
    f : binary file
        The recording.
    group : tuple of int
        ``QuickSummary.chunk_index_group``.

    Returns
    -------
    list of ChunkSpan
        In file order.

    """
    f.seek(group[0])
    data = f.read(group[1])
    spans: list[ChunkSpan] = []
    pos = 0
    head = _RECORD_HEADER
    while pos + head.size <= len(data):
        opcode, length = head.unpack_from(data, pos)
        pos += head.size
        if opcode == Opcode.CHUNK_INDEX and length >= _CHUNK_INDEX_HEAD.size:
            spans.append(ChunkSpan(*_CHUNK_INDEX_HEAD.unpack_from(data, pos)))
        pos += length
    return spans


def read_chunk(f: IO[bytes], span: ChunkSpan) -> Chunk:
    """Read one chunk record (still compressed) through its span."""
    f.seek(span.offset)
    data = f.read(span.length)
    opcode, length = _RECORD_HEADER.unpack_from(data, 0)
    if opcode != Opcode.CHUNK:
        msg = f"expected a chunk at offset {span.offset}, found opcode {opcode}"
        raise ValueError(msg)
    stream = ReadDataStream(io.BytesIO(data[_RECORD_HEADER.size : _RECORD_HEADER.size + length]))
    chunk: Chunk = Chunk.read(stream)
    return chunk


_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")
"""A Message record's fixed part: channel id, sequence, log time, publish time."""


def decompress_chunk(chunk: Chunk) -> bytes:
    """The chunk's records, decompressed and CRC-checked (``ValueError`` otherwise)."""
    if chunk.compression == "zstd":
        data: bytes = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame  # type: ignore[import-not-found,unused-ignore]

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:
        msg = f"unsupported chunk compression {chunk.compression!r}"
        raise ValueError(msg)
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        msg = "chunk CRC mismatch"
        raise ValueError(msg)
    return data


def chunk_messages(
    chunk: Chunk,
    channel_ids: set[int] | None,
    start_ns: int | None,
    end_ns: int | None,
) -> Iterator[tuple[int, int, bytes]]:
    """The messages of a chunk that match, as ``(channel_id, log_time, data)``, in file order.

    ``mcap.stream_reader.breakup_chunk`` builds a stream and a record object
    for every record (~15 us each); this walks the decompressed bytes with
    one ``unpack_from`` per record and copies only the matching payloads.

    Parameters
    ----------
    chunk : Chunk
        From ``read_chunk``.
    channel_ids : set of int, optional
        Only these channels.
    start_ns, end_ns : int, optional
        Only ``start_ns <= log_time < end_ns``.

    Yields
    ------
    tuple of (int, int, bytes)
        One per matching message.

    Raises
    ------
    ValueError
        A chunk that does not decompress, fails its CRC, or whose records overrun it.

    """
    data = decompress_chunk(chunk)
    head = _RECORD_HEADER
    message_head = _MESSAGE_HEAD
    pos = 0
    size = len(data)
    low = -1 if start_ns is None else start_ns
    high = 1 << 64 if end_ns is None else end_ns
    while pos < size:
        if pos + head.size > size:
            msg = "truncated record in chunk"
            raise ValueError(msg)
        opcode, length = head.unpack_from(data, pos)
        body = pos + head.size
        pos = body + length
        if pos > size:
            msg = "record runs past the end of its chunk"
            raise ValueError(msg)
        if opcode != Opcode.MESSAGE:
            continue
        channel_id, _sequence, log_time, _publish = message_head.unpack_from(data, body)
        if channel_ids is not None and channel_id not in channel_ids:
            continue
        if low <= log_time < high:
            yield channel_id, log_time, data[body + message_head.size : pos]
