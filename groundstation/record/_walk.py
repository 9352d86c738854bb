"""One pass over an MCAP data section: what is intact, where it is, and what it holds.

Salvage and the reader of unfinished files need the same facts: the records
that are intact up to the first bad byte, the chunks with their time spans
and message indexes, the schemas, channels, per-channel counts, metadata and
attachments with their offsets. This walk reads the top-level records with
one ``unpack`` each, decompresses and CRC-checks every chunk, and walks the
messages inside with ``unpack_from`` (``_mcapfile``): about 10x the speed of
``StreamReader``, which builds a stream and an object per record.

A file that holds messages outside chunks (not written by this station) is
flagged ``unchunked``; callers then use the slow, general ``RecordScan``.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Final

import msgspec
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
)

from groundstation.record._mcapfile import MAGIC, ChunkSpan, decompress_chunk
from groundstation.record.overview import OverviewBuilder

__all__ = ["MessageCallback", "OverviewFeed", "WalkResult", "walk"]

_RECORD_HEADER: Final = struct.Struct("<BQ")
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")
_U16: Final = struct.Struct("<H")

MessageCallback = Callable[[Channel, int, bytes], None]
"""Called for every intact message: its channel, log time and payload."""

_OVERVIEW_TOPICS: Final = frozenset({"/telemetry", "/link", "/params", "/log"})


class OverviewFeed:
    """A ``MessageCallback`` that rebuilds the overview from the walked messages."""

    def __init__(self) -> None:
        self.builder = OverviewBuilder()
        self.fed = 0
        self._decode = msgspec.json.Decoder().decode

    def __call__(self, channel: Channel, log_time: int, data: bytes) -> None:
        topic = channel.topic
        if topic not in _OVERVIEW_TOPICS or channel.message_encoding != "json":
            return
        try:
            value = self._decode(data)
            if isinstance(value, dict):
                self.builder.feed(topic, log_time, value)
                self.fed += 1
        except (msgspec.DecodeError, KeyError, TypeError, ValueError):
            pass


@dataclass
class WalkResult:
    """What the walk found; offsets are byte positions in the file."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    messages: int = 0
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    metadata: list[tuple[MetadataIndex, Metadata]] = field(default_factory=list)
    attachments: list[tuple[AttachmentIndex, Attachment]] = field(default_factory=list)
    good_end: int = 0
    """End of the last intact record (or of the data section at DataEnd)."""
    data_end_seen: bool = False
    unchunked: bool = False
    needs_rewrite: bool = False
    """Chunks without message indexes in the middle: only a rewrite can index them."""
    reindex: tuple[ChunkIndex, dict[int, list[tuple[int, int]]]] | None = None
    """The last chunk, kept without its (cut off) message indexes, and their entries."""
    stop_reason: str | None = None

    @property
    def spans(self) -> list[ChunkSpan]:
        """The intact chunks' positions and time spans."""
        return [
            ChunkSpan(
                c.message_start_time, c.message_end_time, c.chunk_start_offset, c.chunk_length
            )
            for c in self.chunk_indexes
        ]


def _chunk_channels(data: bytes) -> dict[int, int]:
    """Messages per channel of a decompressed chunk (checks that its records fit)."""
    head = _RECORD_HEADER
    per_channel: dict[int, int] = {}
    pos = 0
    size = len(data)
    while pos < size:
        opcode, length = head.unpack_from(data, pos)
        body = pos + head.size
        pos = body + length
        if pos > size:
            msg = "record runs past the end of its chunk"
            raise ValueError(msg)
        if opcode == Opcode.MESSAGE:
            (channel_id,) = _U16.unpack_from(data, body)
            per_channel[channel_id] = per_channel.get(channel_id, 0) + 1
    return per_channel


def _message_index_entries(data: bytes) -> dict[int, list[tuple[int, int]]]:
    """(log time, record offset) per channel of a decompressed chunk: its MessageIndex entries."""
    entries: dict[int, list[tuple[int, int]]] = {}
    head = _RECORD_HEADER
    pos = 0
    while pos < len(data):
        opcode, length = head.unpack_from(data, pos)
        if opcode == Opcode.MESSAGE:
            channel_id, _seq, log_time, _pub = _MESSAGE_HEAD.unpack_from(data, pos + head.size)
            entries.setdefault(channel_id, []).append((log_time, pos))
        pos += head.size + length
    return entries


def _chunk_records(data: bytes, result: WalkResult, on_message: MessageCallback | None) -> None:
    """Take an accepted chunk: schemas, channels, times, and every message to the callback."""
    head = _RECORD_HEADER
    message_head = _MESSAGE_HEAD
    pos = 0
    size = len(data)
    channels = result.channels
    first = result.messages == 0
    start, end = result.start_ns, result.end_ns
    while pos < size:
        opcode, length = head.unpack_from(data, pos)
        body = pos + head.size
        pos = body + length
        if pos > size:
            msg = "record runs past the end of its chunk"
            raise ValueError(msg)
        if opcode == Opcode.MESSAGE:
            channel_id, _seq, log_time, _pub = message_head.unpack_from(data, body)
            if first:
                start = end = log_time
                first = False
            elif log_time < start:
                start = log_time
            elif log_time > end:
                end = log_time
            if on_message is not None:
                channel = channels.get(channel_id)
                if channel is not None:
                    on_message(channel, log_time, data[body + message_head.size : pos])
        elif opcode == Opcode.SCHEMA:
            schema = Schema.read(ReadDataStream(io.BytesIO(data[body:pos])))
            result.schemas.setdefault(schema.id, schema)
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(ReadDataStream(io.BytesIO(data[body:pos])))
            channels.setdefault(channel.id, channel)
    result.start_ns, result.end_ns = start, end


def walk(  # noqa: PLR0912, PLR0915  (one branch per record kind, read top to bottom)
    f: IO[bytes],
    size: int,
    on_message: MessageCallback | None = None,
) -> WalkResult:
    """Walk the data section of a file up to its first bad byte (or its DataEnd).

    Parameters
    ----------
    f : binary file
        Seekable, starting with the MCAP magic.
    size : int
        The file's size.
    on_message : callable, optional
        Called for every message of every intact chunk, in file order.

    Returns
    -------
    WalkResult
        Never raises on bad data: ``stop_reason`` says where and why it stopped.

    """
    result = WalkResult()
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        result.stop_reason = "no MCAP magic at the start"
        return result
    pos = len(MAGIC)
    result.good_end = pos
    open_chunk: ChunkIndex | None = None
    open_counts: dict[int, int] = {}
    open_data = b""
    while True:
        if open_chunk is not None and set(open_counts) <= set(open_chunk.message_index_offsets):
            # A chunk counts once every channel in it has its message index.
            result.chunk_indexes.append(open_chunk)
            _chunk_records(open_data, result, on_message)
            for channel_id, n in open_counts.items():
                result.counts[channel_id] = result.counts.get(channel_id, 0) + n
                result.messages += n
            open_chunk, open_data = None, b""
            result.good_end = pos
        if pos == size:
            if open_chunk is not None:
                where = open_chunk.chunk_start_offset
                result.stop_reason = (
                    f"the file ends inside the indexes of the chunk at byte {where}"
                )
            else:
                result.stop_reason = f"the file ends after {pos} bytes without a footer"
            break
        raw = f.read(_RECORD_HEADER.size)
        if len(raw) < _RECORD_HEADER.size:
            result.stop_reason = f"the file ends inside a record header at byte {pos}"
            break
        opcode, length = _RECORD_HEADER.unpack(raw)
        if pos + _RECORD_HEADER.size + length > size:
            result.stop_reason = f"the file ends inside a record at byte {pos} (opcode {opcode})"
            break
        if opcode == Opcode.MESSAGE_INDEX and open_chunk is not None:
            body = f.read(min(length, _U16.size))
            f.seek(length - len(body), io.SEEK_CUR)
            (channel_id,) = _U16.unpack(body)
            open_chunk.message_index_offsets[channel_id] = pos
            open_chunk.message_index_length += _RECORD_HEADER.size + length
            pos += _RECORD_HEADER.size + length
            continue
        if open_chunk is not None:
            # Another record before the open chunk's indexes were complete: a writer
            # without message indexes. Only the last chunk's can be rebuilt at the end.
            result.needs_rewrite = True
            result.stop_reason = f"chunk at byte {open_chunk.chunk_start_offset} lacks indexes"
            return result
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            result.data_end_seen = True
            result.good_end = pos
            break
        body = f.read(length)
        record_start = pos
        pos += _RECORD_HEADER.size + length
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.CHUNK:
                chunk = Chunk.read(stream)
                open_data = decompress_chunk(chunk)
                open_counts = _chunk_channels(open_data)
                open_chunk = ChunkIndex(
                    message_start_time=chunk.message_start_time,
                    message_end_time=chunk.message_end_time,
                    chunk_start_offset=record_start,
                    chunk_length=pos - record_start,
                    message_index_offsets={},
                    message_index_length=0,
                    compression=chunk.compression,
                    compressed_size=len(chunk.data),
                    uncompressed_size=chunk.uncompressed_size,
                )
                continue
            if opcode == Opcode.HEADER:
                result.header = Header.read(stream)
            elif opcode == Opcode.SCHEMA:
                schema = Schema.read(stream)
                result.schemas.setdefault(schema.id, schema)
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(stream)
                result.channels.setdefault(channel.id, channel)
            elif opcode == Opcode.METADATA:
                metadata = Metadata.read(stream)
                index = MetadataIndex(record_start, pos - record_start, metadata.name)
                result.metadata.append((index, metadata))
            elif opcode == Opcode.ATTACHMENT:
                attachment = Attachment.read(stream)
                attachment_index = AttachmentIndex(
                    offset=record_start,
                    length=pos - record_start,
                    create_time=attachment.create_time,
                    log_time=attachment.log_time,
                    data_size=len(attachment.data),
                    name=attachment.name,
                    media_type=attachment.media_type,
                )
                result.attachments.append((attachment_index, attachment))
            elif opcode == Opcode.MESSAGE:
                result.unchunked = True
                result.stop_reason = "messages outside chunks"
                break
        except Exception as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            result.stop_reason = f"bad data in the record at byte {record_start}: {text}"
            break
        result.good_end = pos
    if open_chunk is not None:
        # An intact last chunk whose message indexes were cut off (killed between the
        # two writes): keep it; its indexes are rebuilt from its records.
        open_chunk.message_index_offsets = {}
        open_chunk.message_index_length = 0
        result.chunk_indexes.append(open_chunk)
        result.reindex = (open_chunk, _message_index_entries(open_data))
        _chunk_records(open_data, result, on_message)
        for channel_id, n in open_counts.items():
            result.counts[channel_id] = result.counts.get(channel_id, 0) + n
            result.messages += n
        result.good_end = open_chunk.chunk_start_offset + open_chunk.chunk_length
    return result
