"""One pass over an MCAP data section: what is intact, where it is, what it holds, and what is not.

Salvage and the reader of unfinished files need the same facts: the intact
records, the chunks with their time spans and message indexes, the schemas,
channels, per-channel counts, metadata and attachments with their offsets.
This walk reads the top-level records with one ``unpack`` each, decompresses
and CRC-checks every chunk, and walks the messages inside with
``unpack_from`` (``_mcapfile``): about 10x the speed of ``StreamReader``,
which builds a stream and an object per record.

A damaged record (a chunk whose CRC, compression or record lengths fail, a
record header that makes no sense) does not end the walk: its bytes are
skipped up to the next record that proves itself intact (a chunk that
decompresses to its CRC, a metadata or attachment record that parses exactly
and is followed by a record header, a DataEnd), and the skipped range is
reported as a ``Damage`` with what it held where that is known (the damaged
chunk's header times, its message indexes' counts). Message indexes are
checked against the chunk they follow and rebuilt when they do not match
(or are missing), so no message is lost to a bad index.

A file that holds messages outside chunks (not written by this station) is
flagged ``unchunked``; callers then use the slow, general ``RecordScan``.
"""

from __future__ import annotations

import io
import re
import struct
import sys
import zlib
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Final

import msgspec
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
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

from groundstation import __version__ as STATION_VERSION
from groundstation.record._mcapfile import MAGIC, ChunkSpan, decompress_chunk
from groundstation.record.overview import OverviewBuilder
from groundstation.record.recorder import station_channels

__all__ = [
    "Damage",
    "MessageCallback",
    "OverviewFeed",
    "Piece",
    "WalkResult",
    "message_index_records",
    "walk",
]

_RECORD_HEADER: Final = struct.Struct("<BQ")
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")
_U16: Final = struct.Struct("<H")
_U32: Final = struct.Struct("<I")
_CHUNK_HEAD: Final = struct.Struct("<QQQII")
"""A chunk's fixed fields: start and end time, uncompressed size and CRC, compression length."""
_INDEX_HEAD: Final = struct.Struct("<BQHI")
"""A MessageIndex record's opcode, length, channel id and the byte length of its entries."""
_ENTRY: Final = struct.Struct("<QQ")
_MAX_COMPRESSION_NAME: Final = 16
_MAX_UNCOMPRESSED: Final = 1 << 32
_RESYNC_BLOCK: Final = 1 << 20
_RESYNC_CANDIDATES: Final = re.compile(b"[\x06\x09\x0c\x0f]")
"""The opcodes a resync may land on: CHUNK, ATTACHMENT, METADATA, DATA_END."""
_KNOWN_OPCODES: Final = frozenset(int(o) for o in Opcode)
_USER_OPCODES: Final = 0x80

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


@dataclass(frozen=True, slots=True)
class Damage:
    """A byte range that was skipped, and what it held as far as the file still says.

    Attributes
    ----------
    start, end : int
        Byte offsets of the skipped range (end exclusive).
    reason : str
        One line: what was wrong at ``start``.
    start_ns, end_ns : int or None
        Log times the range held: from the damaged chunk's message indexes or
        header, else the gap between the intact chunks on either side; None
        when neither is known.
    times_from : str
        Where those times come from: ``message indexes``, ``chunk header``,
        ``neighbouring chunks`` or ``unknown``.
    counts : dict of int to int, or None
        Messages per channel id in the range (from its message indexes), None
        when unknown.

    """

    start: int
    end: int
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None
    times_from: str = "unknown"
    counts: dict[int, int] | None = None


@dataclass(slots=True)
class Piece:
    """An intact byte range of the source, in file order, to copy into a salvaged file.

    A chunk piece holds the chunk record and, when they were verified, its
    message indexes (``chunk`` gives their offsets in the source); otherwise
    ``index_entries`` holds the rebuilt entries to write after the chunk.
    """

    start: int
    end: int
    chunk: ChunkIndex | None = None
    index_entries: dict[int, array[int]] | None = None
    fixed_length: int | None = None
    """The chunk record's true length, when the one in its header was damaged."""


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
    """The intact chunks, with the positions of their indexes in the source (unverified: empty)."""
    metadata: list[tuple[MetadataIndex, Metadata]] = field(default_factory=list)
    attachments: list[tuple[AttachmentIndex, Attachment]] = field(default_factory=list)
    pieces: list[Piece] = field(default_factory=list)
    damage: list[Damage] = field(default_factory=list)
    repaired: list[str] = field(default_factory=list)
    """Faults fixed without losing a message (a rebuilt message index, a wrong chunk time)."""
    good_end: int = 0
    """End of the last intact record (or of the data section at DataEnd)."""
    data_end_seen: bool = False
    unchunked: bool = False
    needs_rewrite: bool = False
    """Never set any more: chunks without message indexes get rebuilt ones. Kept for callers."""
    cut: bool = False
    """The file ends inside a record (a recording killed mid-write), after the last intact one."""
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

    @property
    def damaged_bytes(self) -> int:
        """Bytes skipped as damaged (not counting a cut tail)."""
        return sum(d.end - d.start for d in self.damage)


@dataclass(slots=True)
class _Contents:
    """A decompressed chunk's messages: index entries per channel and the time span."""

    entries: dict[int, array[int]]
    """Per channel id, (log time, record offset) pairs, flat: a MessageIndex's entries."""
    start_ns: int
    end_ns: int
    messages: int


def _check_records(data: bytes) -> None:
    """``ValueError`` unless the records of a decompressed chunk fit it exactly."""
    head = _RECORD_HEADER
    pos = 0
    size = len(data)
    while pos < size:
        if pos + head.size > size:
            msg = "truncated record in chunk"
            raise ValueError(msg)
        opcode, length = head.unpack_from(data, pos)
        pos += head.size + length
        if pos > size:
            msg = "record runs past the end of its chunk"
            raise ValueError(msg)
        if opcode == Opcode.MESSAGE and length < _MESSAGE_HEAD.size:
            msg = "message record shorter than its fixed fields"
            raise ValueError(msg)


def _contents(  # noqa: PLR0912  (one branch per record kind, in one pass for speed)
    data: bytes, result: WalkResult, on_message: MessageCallback | None
) -> _Contents:
    """Take an accepted chunk in one pass: index entries, time span, schemas, channels.

    Every message goes to the callback; ``ValueError`` when a record overruns the chunk.
    """
    head = _RECORD_HEADER
    message_head = _MESSAGE_HEAD
    entries: dict[int, array[int]] = {}
    channels = result.channels
    pos = 0
    size = len(data)
    start = end = 0
    n = 0
    while pos < size:
        if pos + head.size > size:
            msg = "truncated record in chunk"
            raise ValueError(msg)
        opcode, length = head.unpack_from(data, pos)
        body = pos + head.size
        nxt = body + length
        if nxt > size:
            msg = "record runs past the end of its chunk"
            raise ValueError(msg)
        if opcode == Opcode.MESSAGE:
            if length < message_head.size:
                msg = "message record shorter than its fixed fields"
                raise ValueError(msg)
            channel_id, _seq, log_time, _pub = message_head.unpack_from(data, body)
            if n == 0:
                start = end = log_time
            elif log_time < start:
                start = log_time
            elif log_time > end:
                end = log_time
            n += 1
            pairs = entries.get(channel_id)
            if pairs is None:
                pairs = entries[channel_id] = array("Q")
            pairs.append(log_time)
            pairs.append(pos)
            channel = channels.get(channel_id)
            if channel is None:
                channel = _station_fallback(result, channel_id)
            if on_message is not None and channel is not None:
                on_message(channel, log_time, data[body + message_head.size : nxt])
        elif opcode == Opcode.SCHEMA:
            schema = Schema.read(ReadDataStream(io.BytesIO(data[body:nxt])))
            result.schemas.setdefault(schema.id, schema)
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(ReadDataStream(io.BytesIO(data[body:nxt])))
            channels.setdefault(channel.id, channel)
        pos = nxt
    return _Contents(entries, start, end, n)


def message_index_records(entries: dict[int, array[int]]) -> dict[int, bytes]:
    """The MessageIndex records (header included) for a chunk's entries, per channel id.

    Byte for byte what ``mcap.writer.Writer`` writes after a chunk: entries in
    record order, channels in the order they first appear.
    """
    out: dict[int, bytes] = {}
    for channel_id, pairs in entries.items():
        if sys.byteorder == "little":
            body = pairs.tobytes()
        else:  # MCAP is little-endian
            swapped = array("Q", pairs)
            swapped.byteswap()
            body = swapped.tobytes()
        out[channel_id] = (
            _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body)) + body
        )
    return out


def _station_fallback(result: WalkResult, channel_id: int) -> Channel | None:
    """The station's own definition of a channel whose record was lost with a damaged chunk."""
    library = result.header.library if result.header is not None else ""
    if not library.startswith("groundstation/"):
        return None
    schemas, channels = station_channels()
    channel = channels.get(channel_id)
    if channel is None:
        return None
    result.channels[channel_id] = channel
    schema = schemas[channel.schema_id]
    result.schemas.setdefault(schema.id, schema)
    ours = f"groundstation/{STATION_VERSION} "
    version = "" if library.startswith(ours) else f" (the file is from {library.split()[0]})"
    result.repaired.append(
        f"channel {channel_id} ({channel.topic}) was defined in a damaged chunk: "
        f"given back from this station's topics{version}"
    )
    return channel


@dataclass(slots=True)
class _OpenChunk:
    """A chunk read intact whose message indexes are still being read."""

    start: int
    end: int
    chunk: Chunk
    data: bytes
    fixed_length: int | None = None
    indexes: list[tuple[int, bytes]] = field(default_factory=list)
    """(offset, record bytes) of each MessageIndex record that follows it."""


def _read_chunk(body: bytes) -> tuple[Chunk, bytes]:
    chunk: Chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
    if chunk.uncompressed_size > _MAX_UNCOMPRESSED:
        msg = f"implausible uncompressed size {chunk.uncompressed_size}"
        raise ValueError(msg)
    data = decompress_chunk(chunk)
    if len(data) != chunk.uncompressed_size:
        msg = f"chunk holds {len(data)} bytes, its header says {chunk.uncompressed_size}"
        raise ValueError(msg)
    if not chunk.uncompressed_crc:
        _check_records(data)  # no CRC to vouch for them
    return chunk, data


def _close_chunk(
    open_chunk: _OpenChunk, result: WalkResult, on_message: MessageCallback | None
) -> None:
    """Accept a chunk: verify (or rebuild) its message indexes, count its messages."""
    c = open_chunk
    indexes_end = c.end + sum(len(record) for _o, record in c.indexes)
    try:
        contents = _contents(c.data, result, on_message)
    except (ValueError, McapError) as exc:
        # Its CRC held, so the writer wrote it so: not ours to repair.
        result.damage.append(
            Damage(
                c.start,
                indexes_end,
                f"damaged chunk at byte {c.start}: {exc}",
                c.chunk.message_start_time,
                c.chunk.message_end_time,
                "chunk header",
            )
        )
        return
    expected = message_index_records(contents.entries)
    seen = {}
    for offset, record in c.indexes:
        (channel_id,) = _U16.unpack_from(record, _RECORD_HEADER.size)
        seen[channel_id] = (offset, record)
    verified = set(seen) == set(expected) and all(seen[ch][1] == expected[ch] for ch in expected)
    start_ns, end_ns = c.chunk.message_start_time, c.chunk.message_end_time
    if contents.messages and (start_ns, end_ns) != (contents.start_ns, contents.end_ns):
        result.repaired.append(
            f"the chunk at byte {c.start} gave wrong times in its header; "
            "its index uses its messages' times"
        )
        start_ns, end_ns = contents.start_ns, contents.end_ns
    index = ChunkIndex(
        message_start_time=start_ns,
        message_end_time=end_ns,
        chunk_start_offset=c.start,
        chunk_length=c.end - c.start,
        message_index_offsets={},
        message_index_length=0,
        compression=c.chunk.compression,
        compressed_size=len(c.chunk.data),
        uncompressed_size=c.chunk.uncompressed_size,
    )
    if verified:
        index.message_index_offsets = {ch: seen[ch][0] for ch in expected}
        index.message_index_length = sum(len(record) for _o, record in c.indexes)
        end = c.end + index.message_index_length
        result.pieces.append(Piece(c.start, end, index, fixed_length=c.fixed_length))
    else:
        if c.indexes:
            result.repaired.append(
                f"the message indexes after the chunk at byte {c.start} do not match it: rebuilt"
            )
        end = indexes_end
        result.pieces.append(Piece(c.start, c.end, index, contents.entries, c.fixed_length))
    result.chunk_indexes.append(index)
    if contents.messages:
        if result.messages == 0:
            result.start_ns, result.end_ns = contents.start_ns, contents.end_ns
        else:
            result.start_ns = min(result.start_ns, contents.start_ns)
            result.end_ns = max(result.end_ns, contents.end_ns)
    for channel_id, pairs in contents.entries.items():
        result.counts[channel_id] = result.counts.get(channel_id, 0) + len(pairs) // 2
        result.messages += len(pairs) // 2
    result.good_end = end


def _add_piece(result: WalkResult, start: int, end: int) -> None:
    last = result.pieces[-1] if result.pieces else None
    if last is not None and last.chunk is None and last.end == start:
        last.end = end
    else:
        result.pieces.append(Piece(start, end))
    result.good_end = end


def _read_at(f: IO[bytes], offset: int, n: int) -> bytes:
    f.seek(offset)
    return f.read(n)


def _header_fits(f: IO[bytes], offset: int, size: int) -> bool:
    """A known record header at ``offset`` whose record ends inside the file (or the file's end)."""
    if offset == size:
        return True
    raw = _read_at(f, offset, _RECORD_HEADER.size)
    if len(raw) < _RECORD_HEADER.size:
        return False
    opcode, length = _RECORD_HEADER.unpack(raw)
    return opcode in _KNOWN_OPCODES and offset + _RECORD_HEADER.size + length <= size


def _chunk_head_plausible(head: bytes, length: int) -> bool:
    """A chunk's fixed fields agree with each other and with the record's length."""
    fixed = _RECORD_HEADER.size + _CHUNK_HEAD.size
    if length < _CHUNK_HEAD.size + 8 or len(head) < fixed:
        return False
    start_ns, end_ns, usize, _crc, name_len = _CHUNK_HEAD.unpack_from(head, _RECORD_HEADER.size)
    if name_len > _MAX_COMPRESSION_NAME or start_ns > end_ns or usize > _MAX_UNCOMPRESSED:
        return False
    if len(head) < fixed + name_len + 8:
        return False
    if head[fixed : fixed + name_len] not in (b"", b"zstd", b"lz4"):
        return False
    (records_length,) = struct.unpack_from("<Q", head, fixed + name_len)
    return bool(records_length == length - (_CHUNK_HEAD.size + name_len + 8))


def _chunk_own_length(f: IO[bytes], pos: int, size: int) -> int | None:
    """A chunk record's length as its own fields give it (None: they make no sense)."""
    head = _read_at(f, pos, _RECORD_HEADER.size + _CHUNK_HEAD.size + _MAX_COMPRESSION_NAME + 8)
    fixed = _RECORD_HEADER.size + _CHUNK_HEAD.size
    if len(head) < fixed:
        return None
    start_ns, end_ns, _usize, _crc, name_len = _CHUNK_HEAD.unpack_from(head, _RECORD_HEADER.size)
    if name_len > _MAX_COMPRESSION_NAME or start_ns > end_ns or len(head) < fixed + name_len + 8:
        return None
    if head[fixed : fixed + name_len] not in (b"", b"zstd", b"lz4"):
        return None
    (records_length,) = struct.unpack_from("<Q", head, fixed + name_len)
    length = _CHUNK_HEAD.size + name_len + 8 + records_length
    return length if pos + _RECORD_HEADER.size + length <= size else None


def _proves_intact(f: IO[bytes], q: int, head: bytes, size: int) -> bool:  # noqa: PLR0911
    """Whether the record at ``q`` (``head``: its first bytes) is intact beyond doubt."""
    opcode, length = _RECORD_HEADER.unpack_from(head, 0)
    end = q + _RECORD_HEADER.size + length
    if end > size:
        return False
    if opcode == Opcode.DATA_END:
        return length == 4 and end < size and _header_fits(f, end, size)
    if opcode == Opcode.CHUNK:
        if not _chunk_head_plausible(head, length):
            return False
        try:
            _read_chunk(_read_at(f, q + _RECORD_HEADER.size, length))
        except Exception:  # any failure means "not a chunk here"
            return False
        return True
    body = _read_at(f, q + _RECORD_HEADER.size, length)
    if len(body) != length:
        return False
    try:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.METADATA:
            Metadata.read(stream)
        else:
            Attachment.read(stream)
            (crc,) = _U32.unpack_from(body, length - 4)
            if crc and zlib.crc32(body[:-4]) != crc:
                return False
    except Exception:  # any failure means "not this record here"
        return False
    return stream.count == length and _header_fits(f, end, size)


def _resync(f: IO[bytes], start: int, size: int) -> int | None:
    """The offset of the next record after ``start`` that proves itself intact, or None."""
    margin = _RECORD_HEADER.size + _CHUNK_HEAD.size + _MAX_COMPRESSION_NAME + 8
    block_start = start
    while block_start < size:
        buf = _read_at(f, block_start, _RESYNC_BLOCK + margin)
        limit = min(_RESYNC_BLOCK, len(buf))
        for match in _RESYNC_CANDIDATES.finditer(buf, 0, limit):
            i = match.start()
            if i + _RECORD_HEADER.size > len(buf):
                break
            q = block_start + i
            if _proves_intact(f, q, buf[i : i + margin], size):
                return q
        block_start += _RESYNC_BLOCK
    return None


def _damaged_chunk_facts(
    f: IO[bytes], start: int, body: bytes, end: int, size: int
) -> tuple[int | None, int | None, str, dict[int, int] | None, int]:
    """What a damaged chunk held: times, counts (from its message indexes) and where they end.

    Returns start_ns, end_ns, where the times come from, counts per channel
    id, and where to look for the next intact record: after its message
    indexes, or (none found, so its length is in doubt) the byte after ``start``.
    """
    start_ns: int | None = None
    end_ns: int | None = None
    source = "unknown"
    if len(body) >= _CHUNK_HEAD.size:
        head_start, head_end, _usize, _crc, _name = _CHUNK_HEAD.unpack_from(body, 0)
        if head_start <= head_end:
            start_ns, end_ns, source = head_start, head_end, "chunk header"
    counts: dict[int, int] = {}
    low: int | None = None
    high: int | None = None
    pos = end
    while pos + _INDEX_HEAD.size <= size:
        raw = _read_at(f, pos, _INDEX_HEAD.size)
        opcode, length, channel_id, entries_length = _INDEX_HEAD.unpack(raw)
        if (
            opcode != Opcode.MESSAGE_INDEX
            or length != 2 + 4 + entries_length
            or entries_length % _ENTRY.size
            or pos + _RECORD_HEADER.size + length > size
        ):
            break
        data = f.read(entries_length)
        for log_time, _offset in _ENTRY.iter_unpack(data):
            low = log_time if low is None or log_time < low else low
            high = log_time if high is None or log_time > high else high
        counts[channel_id] = counts.get(channel_id, 0) + entries_length // _ENTRY.size
        pos += _RECORD_HEADER.size + length
    if counts and low is not None and high is not None:
        # The indexes are their own records, outside the damaged bytes: trust them first.
        start_ns, end_ns, source = low, high, "message indexes"
    # Indexes found right after it prove its length; else the next record may start inside it.
    after = pos if counts else start + 1
    return start_ns, end_ns, source, (counts or None), after


def walk(  # noqa: PLR0912, PLR0915  (one branch per record kind, read top to bottom)
    f: IO[bytes],
    size: int,
    on_message: MessageCallback | None = None,
) -> WalkResult:
    """Walk the data section of a file to its DataEnd or its end, skipping damaged records.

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
        Never raises on bad data: ``damage`` lists what was skipped,
        ``stop_reason`` says where and why the walk ended early.

    """
    result = WalkResult()
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        result.stop_reason = "no MCAP magic at the start"
        return result
    pos = len(MAGIC)
    result.good_end = pos
    open_chunk: _OpenChunk | None = None

    def skip(at: int, reason: str, *, body: bytes | None = None, end: int = 0) -> int | None:
        """Record the damage at ``at``; the offset to go on from, None when nothing is left."""
        facts: tuple[int | None, int | None, str, dict[int, int] | None, int] = (
            None,
            None,
            "unknown",
            None,
            at + 1,
        )
        if body is not None:
            facts = _damaged_chunk_facts(f, at, body, end, size)
        start_ns, end_ns, times_from, counts, after = facts
        nxt = _resync(f, after, size)
        result.damage.append(
            Damage(at, size if nxt is None else nxt, reason, start_ns, end_ns, times_from, counts)
        )
        return nxt

    while True:
        if pos >= size:
            if open_chunk is not None:
                _close_chunk(open_chunk, result, on_message)
                open_chunk = None
            result.stop_reason = f"the file ends after {pos} bytes without a footer"
            break
        raw = _read_at(f, pos, _RECORD_HEADER.size)
        opcode, length = (
            _RECORD_HEADER.unpack(raw) if len(raw) == _RECORD_HEADER.size else (-1, size)
        )
        end = pos + _RECORD_HEADER.size + length
        if opcode == Opcode.MESSAGE_INDEX and open_chunk is not None and end <= size:
            if length >= 2 + 4:
                open_chunk.indexes.append((pos, raw + f.read(length)))
            pos = end  # a too short one is left out: the indexes are rebuilt
            continue
        if open_chunk is not None:
            _close_chunk(open_chunk, result, on_message)
            open_chunk = None
        if opcode == Opcode.CHUNK:
            own = _chunk_own_length(f, pos, size)
            if own is not None and own != length:
                # A damaged record length: the chunk's own fields say where it ends.
                try:
                    chunk, data = _read_chunk(_read_at(f, pos + _RECORD_HEADER.size, own))
                except Exception:  # then it is damaged for real: handled below
                    pass
                else:
                    result.repaired.append(
                        f"the chunk at byte {pos} said its record is {length} bytes, "
                        f"its fields {own}: read (and written) as {own}"
                    )
                    end = pos + _RECORD_HEADER.size + own
                    open_chunk = _OpenChunk(pos, end, chunk, data, fixed_length=own)
                    pos = end
                    continue
        if opcode >= _USER_OPCODES and end <= size:
            pos = end  # records for other tools (MCAP reserves 0x80-0xff): skipped
            continue
        if end > size or opcode not in _KNOWN_OPCODES:
            known = opcode in _KNOWN_OPCODES or opcode == -1
            nxt = _resync(f, pos + 1, size)
            if nxt is None and known:
                # Nothing intact after it: the file was cut while this record was written.
                result.cut = True
                result.stop_reason = f"the file ends inside a record at byte {pos}"
                break
            what = (
                f"a record at byte {pos} claims {length} bytes, past the end of the file"
                if known
                else f"no record at byte {pos} (opcode {opcode})"
            )
            start_ns, end_ns, times_from = None, None, "unknown"
            if opcode == Opcode.CHUNK:
                head = _read_at(f, pos + _RECORD_HEADER.size, _CHUNK_HEAD.size)
                start_ns, end_ns, times_from, _c, _a = _damaged_chunk_facts(
                    f, pos, head, size, size
                )
            end_of_damage = size if nxt is None else nxt
            result.damage.append(Damage(pos, end_of_damage, what, start_ns, end_ns, times_from))
            if nxt is None:
                result.stop_reason = f"nothing intact after byte {pos}"
                break
            pos = nxt
            continue
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            result.data_end_seen = True
            result.good_end = pos
            break
        body = _read_at(f, pos + _RECORD_HEADER.size, length)
        record_start = pos
        try:
            if opcode == Opcode.CHUNK:
                chunk, data = _read_chunk(body)
                open_chunk = _OpenChunk(pos, end, chunk, data)
                pos = end
                continue
            stream = ReadDataStream(io.BytesIO(body))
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
                index = MetadataIndex(record_start, end - record_start, metadata.name)
                result.metadata.append((index, metadata))
            elif opcode == Opcode.ATTACHMENT:
                (crc,) = _U32.unpack_from(body, length - 4)
                if crc and zlib.crc32(body[:-4]) != crc:
                    msg = "attachment CRC mismatch"
                    raise ValueError(msg)
                attachment = Attachment.read(stream)
                attachment_index = AttachmentIndex(
                    offset=record_start,
                    length=end - record_start,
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
            elif opcode == Opcode.MESSAGE_INDEX:
                # The indexes of a chunk that was damaged, or stray ones: not copied.
                pos = end
                continue
            else:
                msg = f"opcode {opcode} does not belong in the data section"
                raise ValueError(msg)
        except Exception as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            kind = "chunk" if opcode == Opcode.CHUNK else "record"
            reason = f"damaged {kind} at byte {record_start}: {text}"
            nxt = skip(
                record_start,
                reason,
                body=body if opcode == Opcode.CHUNK else None,
                end=end,
            )
            if nxt is None:
                result.stop_reason = f"nothing intact after byte {record_start}"
                break
            pos = nxt
            continue
        _add_piece(result, record_start, end)
        pos = end
    _time_the_damage(result)
    if result.damage and result.stop_reason is None:
        first = result.damage[0]
        result.stop_reason = f"skipped damaged bytes {first.start}-{first.end}: {first.reason}"
    elif result.damage:
        first = result.damage[0]
        result.stop_reason = (
            f"{result.stop_reason}; skipped damaged bytes {first.start}-{first.end}"
        )
    return result


def _time_the_damage(result: WalkResult) -> None:
    """Give damage without known times the gap between the intact chunks around it."""
    spans = [
        (c.chunk_start_offset, c.message_end_time, c.message_start_time)
        for c in result.chunk_indexes
    ]
    for i, d in enumerate(result.damage):
        if d.start_ns is not None:
            continue
        before = [end_ns for offset, end_ns, _s in spans if offset < d.start]
        after = [start_ns for offset, _e, start_ns in spans if offset >= d.end]
        if before or after:
            result.damage[i] = Damage(
                d.start,
                d.end,
                d.reason,
                before[-1] if before else None,
                after[0] if after else None,
                "neighbouring chunks",
                d.counts,
            )
