"""Open a recording for review: summary and overview fast, messages on demand.

``open_recording`` never reads every chunk of a finished file: topics and
counts come from the summary's statistics (read without the chunk indexes),
the whole-session series from the ``overview.json`` attachment. Unfinished
(killed, truncated), foreign (another tool's MCAP) and empty recordings open
with what they contain and a one-line note for each thing that is missing;
only a file that is not MCAP at all (or is 0 bytes) is a ``RecordError``.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Self

import msgspec
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

from groundstation.errors import RecordError
from groundstation.record._mcapfile import (
    ChunkSpan,
    FileState,
    QuickSummary,
    chunk_messages,
    file_state,
    read_attachment,
    read_chunk,
    read_chunk_spans,
    read_metadata,
    read_quick_summary,
)
from groundstation.record._scan import RecordScan
from groundstation.record._walk import OverviewFeed, walk
from groundstation.record.overview import (
    OVERVIEW_NAME,
    Overview,
    OverviewBuilder,
    decode_overview,
)

__all__ = ["RecordedMessage", "Recording", "TopicInfo", "open_recording"]

_log = logging.getLogger(__name__)
_NS = 1_000_000_000
_OVERVIEW_TOPICS = frozenset({"/telemetry", "/link", "/params", "/log"})
_json_decode = msgspec.json.decode


def _log_time(message: tuple[int, int, bytes]) -> int:
    return message[1]


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One channel's topic as recorded."""

    topic: str
    count: int
    schema_name: str
    message_encoding: str


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    """One message: topic, station receive time and its decoded JSON.

    ``data`` is None when the channel is not JSON (a foreign file) or the
    payload does not parse; ``raw`` always holds the bytes.
    """

    topic: str
    log_time_ns: int
    data: dict[str, Any] | None
    raw: bytes


def _decode(encoding: str, raw: bytes) -> dict[str, Any] | None:
    if encoding != "json":
        return None
    try:
        value = _json_decode(raw)
    except msgspec.DecodeError:
        return None
    return value if isinstance(value, dict) else None


class Recording:
    """A recording opened for review (use ``open_recording``).

    Attributes
    ----------
    path : Path
        The file.
    complete : bool
        The file has its footer and summary (it was finished or salvaged).
    notes : list of str
        One line per thing that is missing or was repaired on the fly.
    topics : dict of str to TopicInfo
        Every channel's topic with its message count.
    start_ns, end_ns : int
        First and last message log time (ns since the Unix epoch; 0 when empty).
    message_count : int
        All messages.
    session, session_end : dict of str to str
        The ``session`` metadata record (written at start) and ``session_end``
        (at finish); empty when absent.
    robot, sim : dict of str to str
        The ``robot`` metadata record (``name``, ``toml``: the robot file's text) and,
        from the simulator, ``sim`` (``motor_model`` and its options); empty when absent.
    overview : Overview or None
        The ``overview.json`` attachment, or one rebuilt from the messages
        (``overview.rebuilt``); see ``load_overview``.
    library : str
        The writing library named in the MCAP header.

    """

    def __init__(self, path: Path, state: FileState) -> None:
        self.path = path
        self.size_bytes = state.size
        self.complete = state.kind == "complete"
        self.notes: list[str] = []
        self.topics: dict[str, TopicInfo] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.message_count = 0
        self.session: dict[str, str] = {}
        self.session_end: dict[str, str] = {}
        self.robot: dict[str, str] = {}
        self.sim: dict[str, str] = {}
        self.overview: Overview | None = None
        self.library = ""
        self.attachments: list[str] = []
        self._file: IO[bytes] = path.open("rb")
        self._reader: SeekingReader | None = None
        self._summary_ok = False
        """The file's own summary and indexes serve message reads."""
        self._quick: QuickSummary | None = None
        self._spans: list[ChunkSpan] | None = None
        self._channels: dict[int, Channel] = {}
        self._io_lock = threading.Lock()
        """Chunk reads seek the shared file: one at a time (the UI reads from threads)."""

    # -- opening ----------------------------------------------------------------------------

    def _open_complete(self) -> bool:
        try:
            summary = read_quick_summary(self._file)
        except Exception as exc:
            self.notes.append(f"the summary is unreadable ({exc}); read the messages instead")
            return False
        if not summary.has_summary or summary.statistics is None:
            self.notes.append("the file has no summary statistics; counted the messages instead")
            return False
        self._apply_summary(summary)
        try:
            # SeekingReader checks the magic at the stream's current position.
            self._file.seek(0)
            header = SeekingReader(self._file).get_header()
            self.library = header.library
        except Exception:
            self.notes.append("the MCAP header is unreadable")
        return True

    def _apply_summary(self, summary: QuickSummary) -> None:
        stats = summary.statistics
        assert stats is not None
        self._quick = summary
        self._channels = dict(summary.channels)
        for channel_id, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            self._add_topic(
                channel,
                schema,
                stats.channel_message_counts.get(channel_id, 0),
            )
        self.message_count = stats.message_count
        if stats.message_count:
            self.start_ns = stats.message_start_time
            self.end_ns = stats.message_end_time
        for index in summary.metadata_indexes:
            if index.name in {"session", "session_end", "robot", "sim"}:
                try:
                    self._take_metadata(read_metadata(self._file, index))
                except Exception as exc:
                    self.notes.append(f"metadata {index.name!r} is unreadable ({exc})")
        for attachment_index in summary.attachment_indexes:
            self.attachments.append(attachment_index.name)
            if attachment_index.name == OVERVIEW_NAME and self.overview is None:
                try:
                    self._take_overview(read_attachment(self._file, attachment_index))
                except Exception as exc:
                    self.notes.append(f"the overview attachment is unreadable ({exc})")

    def _add_topic(self, channel: Channel, schema: Schema | None, count: int) -> None:
        name = schema.name if schema is not None else ""
        previous = self.topics.get(channel.topic)
        if previous is not None:
            count += previous.count
        self.topics[channel.topic] = TopicInfo(channel.topic, count, name, channel.message_encoding)

    def _take_metadata(self, record: Metadata) -> None:
        if record.name == "session":
            self.session = dict(record.metadata)
        elif record.name == "session_end":
            self.session_end = dict(record.metadata)
        elif record.name == "robot":
            self.robot = dict(record.metadata)
        elif record.name == "sim":
            self.sim = dict(record.metadata)

    def _take_overview(self, attachment: Attachment) -> None:
        try:
            self.overview = decode_overview(attachment.data)
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            self.notes.append(f"the overview attachment is not of this version ({exc})")

    def _open_by_walk(self, *, unfinished: bool) -> bool:
        """Unfinished or summary-less files written in chunks: one fast walk (``_walk``).

        Returns False for files the walk cannot index (messages outside chunks, or
        chunks without message indexes), which then take the general scan.
        """
        feed = OverviewFeed()
        found = walk(self._file, self.size_bytes, on_message=feed)
        if found.unchunked or found.needs_rewrite:
            return False
        if found.header is not None:
            self.library = found.header.library
        self._channels = dict(found.channels)
        for channel_id, channel in found.channels.items():
            schema = found.schemas.get(channel.schema_id)
            self._add_topic(channel, schema, found.counts.get(channel_id, 0))
        self.message_count = found.messages
        self.start_ns, self.end_ns = found.start_ns, found.end_ns
        for _index, metadata in found.metadata:
            self._take_metadata(metadata)
        for _attachment_index, attachment in found.attachments:
            self.attachments.append(attachment.name)
            if attachment.name == OVERVIEW_NAME and self.overview is None:
                self._take_overview(attachment)
        self._spans = found.spans
        if unfinished:
            # A file cut between two records has no reason beyond the missing footer.
            why = f"; {found.stop_reason}" if found.stop_reason else ""
            self.notes.append(
                f"unfinished recording (no footer): {self.message_count} messages readable, "
                f"{found.good_end} of {self.size_bytes} bytes{why}; "
                f"run `groundstation salvage {self.path}`"
            )
        elif found.stop_reason and not found.data_end_seen:
            self.notes.append(f"reading stopped early: {found.stop_reason}")
        if self.overview is None and feed.fed:
            self.overview = feed.builder.build(rebuilt=True)
        return True

    def _open_by_scan(self, *, unfinished: bool) -> None:  # noqa: PLR0912  (one per record kind)
        """Read every record: counts, times, metadata and the overview in one pass."""
        self._file.seek(0)
        scan = RecordScan(self._file, self.size_bytes)
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        counts: dict[int, int] = {}
        builder = OverviewBuilder()
        feeds = False
        start = end = None
        for record in scan:
            if isinstance(record, Message):
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                t = record.log_time
                start = t if start is None or t < start else start
                end = t if end is None or t > end else end
                channel = channels.get(record.channel_id)
                if channel is not None and channel.topic in _OVERVIEW_TOPICS:
                    data = _decode(channel.message_encoding, record.data)
                    if data is not None:
                        try:
                            builder.feed(channel.topic, t, data)
                            feeds = True
                        except (KeyError, TypeError, ValueError):
                            pass
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Metadata):
                self._take_metadata(record)
            elif isinstance(record, Attachment):
                self.attachments.append(record.name)
                if record.name == OVERVIEW_NAME:
                    self._take_overview(record)
            elif isinstance(record, Header):
                self.library = record.library
        for channel_id, channel in channels.items():
            self._add_topic(channel, schemas.get(channel.schema_id), counts.get(channel_id, 0))
        orphans = sum(n for cid, n in counts.items() if cid not in channels)
        if orphans:
            self.notes.append(f"{orphans} messages of unknown channels were skipped")
        self.message_count = sum(counts.values()) - orphans
        self.start_ns = start or 0
        self.end_ns = end or 0
        if unfinished:
            reason = scan.stop_reason or "no footer"
            self.notes.append(
                f"unfinished recording (no footer): {self.message_count} messages readable, "
                f"{scan.good_bytes} of {self.size_bytes} bytes; {reason}; "
                f"run `groundstation salvage {self.path}`"
            )
        elif scan.stop_reason:
            self.notes.append(f"reading stopped early: {scan.stop_reason}")
        if self.overview is None and feeds:
            self.overview = builder.build(rebuilt=True)

    def _describe(self) -> None:
        if self.message_count == 0:
            self.notes.append("the recording holds no messages")
        if not self.session and "/telemetry" not in self.topics:
            library = f" ({self.library})" if self.library else ""
            self.notes.append(
                f"not a groundstation recording{library}: no session metadata and no /telemetry"
            )
        elif "/telemetry" not in self.topics:
            self.notes.append("no /telemetry topic: tilt, J and settling are not available")
        elif not self.session:
            self.notes.append("no session metadata record")

    # -- reading ----------------------------------------------------------------------------

    def load_overview(self, *, rebuild: bool = True) -> Overview | None:
        """The overview; rebuilt from the messages (slow: every chunk) when the file has none.

        Parameters
        ----------
        rebuild : bool
            Read every message to build it when there is no attachment.

        Returns
        -------
        Overview or None
            None when there is nothing to build it from.

        """
        if self.overview is not None or not rebuild:
            return self.overview
        if not (_OVERVIEW_TOPICS & set(self.topics)):
            return None
        builder = OverviewBuilder()
        for message in self.messages(_OVERVIEW_TOPICS):
            if message.data is not None:
                try:
                    builder.feed(message.topic, message.log_time_ns, message.data)
                except (KeyError, TypeError, ValueError):
                    continue
        self.overview = builder.build(rebuilt=True)
        self.notes.append("no overview attachment: rebuilt it by reading every message")
        return self.overview

    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RecordedMessage]:
        """Messages in log-time order, decoded from JSON (only the chunks that meet the window).

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.
        start_ns, end_ns : int, optional
            Only ``start_ns <= log_time < end_ns``.

        Yields
        ------
        RecordedMessage
            One per message.

        """
        wanted = None if topics is None else set(topics)
        if self._summary_ok or self._spans is not None:
            try:
                spans = self._chunk_spans()
                if spans:
                    yield from self._indexed_messages(spans, wanted, start_ns, end_ns)
                else:
                    yield from self._library_messages(wanted, start_ns, end_ns)
            except Exception as exc:  # a damaged chunk: stop there, say so
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                note = (
                    f"reading stopped at a damaged chunk ({reason}); "
                    f"`groundstation salvage --force {self.path}` keeps what is intact"
                )
                if note not in self.notes:
                    self.notes.append(note)
                _log.warning("%s: %s", self.path, note)
            return
        yield from self._scan_messages(wanted, start_ns, end_ns)

    def _chunk_spans(self) -> list[ChunkSpan]:
        if self._spans is None:
            group = self._quick.chunk_index_group if self._quick is not None else None
            with self._io_lock:
                self._spans = [] if group is None else read_chunk_spans(self._file, group)
        return self._spans

    def _indexed_messages(
        self,
        spans: list[ChunkSpan],
        wanted: set[str] | None,
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[RecordedMessage]:
        """Read only the chunks whose time span meets the window, in log-time order.

        Chunks whose spans overlap are read together and their messages merged;
        a live recording's chunks follow each other, so that is one chunk at a time.
        """
        channels = self._channels
        ids = None if wanted is None else {i for i, c in channels.items() if c.topic in wanted}
        selected = sorted(
            (
                s
                for s in spans
                if (start_ns is None or s.end_ns >= start_ns)
                and (end_ns is None or s.start_ns < end_ns)
            ),
            key=lambda s: (s.start_ns, s.offset),
        )
        cluster: list[ChunkSpan] = []
        cluster_end = 0
        for span in selected:
            if cluster and span.start_ns >= cluster_end:
                yield from self._cluster_messages(cluster, ids, start_ns, end_ns)
                cluster = []
            cluster_end = max(cluster_end, span.end_ns) if cluster else span.end_ns
            cluster.append(span)
        if cluster:
            yield from self._cluster_messages(cluster, ids, start_ns, end_ns)

    def _cluster_messages(
        self,
        cluster: list[ChunkSpan],
        ids: set[int] | None,
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[RecordedMessage]:
        found: list[tuple[int, int, bytes]] = []
        for span in cluster:
            with self._io_lock:
                chunk = read_chunk(self._file, span)
            found.extend(chunk_messages(chunk, ids, start_ns, end_ns))
        if len(cluster) > 1:
            found.sort(key=_log_time)  # stable: arrival order among equal times
        elif any(found[i][1] > found[i + 1][1] for i in range(len(found) - 1)):
            found.sort(key=_log_time)
        channels = self._channels
        for channel_id, log_time, data in found:
            channel = channels.get(channel_id)
            if channel is None:
                continue
            yield RecordedMessage(
                channel.topic, log_time, _decode(channel.message_encoding, data), data
            )

    def _library_messages(
        self, wanted: set[str] | None, start_ns: int | None, end_ns: int | None
    ) -> Iterator[RecordedMessage]:
        """Files without chunk indexes: the mcap library's reader."""
        if self._reader is None:
            self._file.seek(0)
            self._reader = SeekingReader(self._file, validate_crcs=False)
        for _schema, channel, message in self._reader.iter_messages(
            topics=None if wanted is None else sorted(wanted),
            starting_at=start_ns,
            ending_before=end_ns,
        ):
            yield RecordedMessage(
                channel.topic,
                message.log_time,
                _decode(channel.message_encoding, message.data),
                message.data,
            )

    def _scan_messages(
        self, wanted: set[str] | None, start_ns: int | None, end_ns: int | None
    ) -> Iterator[RecordedMessage]:
        with self.path.open("rb") as f:
            channels: dict[int, Channel] = {}
            for record in RecordScan(f, self.size_bytes):
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None or (wanted is not None and channel.topic not in wanted):
                        continue
                    t = record.log_time
                    if (start_ns is not None and t < start_ns) or (
                        end_ns is not None and t >= end_ns
                    ):
                        continue
                    yield RecordedMessage(
                        channel.topic,
                        t,
                        _decode(channel.message_encoding, record.data),
                        record.data,
                    )

    @property
    def duration_s(self) -> float:
        """From the first to the last message (s)."""
        return (self.end_ns - self.start_ns) / _NS if self.end_ns > self.start_ns else 0.0

    def close(self) -> None:
        """Release the file."""
        self._reader = None
        self._file.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """Open a recording for review.

    Parameters
    ----------
    path : path
        An MCAP file: finished, unfinished (``.part``), salvaged or foreign.

    Returns
    -------
    Recording
        With ``notes`` saying what is missing; close it (or use ``with``).

    Raises
    ------
    RecordError
        One line, when the file is missing, unreadable, empty (0 bytes) or not MCAP.

    """
    file = Path(path)
    try:
        state = file_state(file)
    except FileNotFoundError:
        msg = f"{file}: no such file"
        raise RecordError(msg) from None
    except IsADirectoryError:
        msg = f"{file}: is a directory, not an MCAP file"
        raise RecordError(msg) from None
    except OSError as exc:
        msg = f"{file}: cannot read ({exc.strerror or exc})"
        raise RecordError(msg) from None
    if state.kind == "empty":
        msg = f"{file}: empty file (0 bytes): nothing was recorded"
        raise RecordError(msg)
    if state.kind == "not_mcap":
        msg = f"{file}: not an MCAP file (no MCAP magic at the start)"
        raise RecordError(msg)
    recording = Recording(file, state)
    try:
        if state.kind == "complete" and recording._open_complete():
            recording._summary_ok = True
        else:
            unfinished = state.kind == "unfinished"
            if not recording._open_by_walk(unfinished=unfinished):
                recording._open_by_scan(unfinished=unfinished)
        recording._describe()
    except BaseException:
        recording.close()
        raise
    return recording
