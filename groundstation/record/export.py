"""CSV export: one file per topic, one row per message, nested fields flattened.

Columns: ``log_time_ns`` (station receive time), ``t_s`` (seconds since the
recording's first message), then the message's fields in schema order; nested
objects become dotted columns (``translation.x``), lists a JSON cell. Only
JSON channels are exported; others are listed as skipped.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from groundstation.errors import RecordError
from groundstation.record.reader import Recording

__all__ = ["ExportReport", "export_csv", "topic_file_name"]

ProgressCallback = Callable[[int, int], None]
"""Called with (messages done, messages in total)."""


@dataclass(frozen=True)
class ExportReport:
    """What ``export_csv`` wrote."""

    files: dict[str, Path] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)


def topic_file_name(topic: str) -> str:
    """``/imu/raw`` -> ``imu_raw.csv``."""
    name = topic.strip("/").replace("/", "_") or "root"
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) + ".csv"


def _flatten(data: dict[str, Any], prefix: str, out: dict[str, Any]) -> None:
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten(value, name + ".", out)
        elif isinstance(value, list):
            out[name] = json.dumps(value, separators=(",", ":"))
        else:
            out[name] = value


class _TopicCsv:
    def __init__(self, path: Path, first: dict[str, Any]) -> None:
        self.path = path
        self.columns = ["log_time_ns", "t_s", *first]
        self.file: IO[str] = path.open("w", newline="", encoding="utf-8")
        self.writer = csv.DictWriter(self.file, self.columns, extrasaction="ignore")
        self.writer.writeheader()
        self.rows = 0


def export_csv(
    recording: Recording,
    directory: str | os.PathLike[str],
    *,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    progress: ProgressCallback | None = None,
) -> ExportReport:
    """Write one CSV per topic.

    Parameters
    ----------
    recording : Recording
        An open recording.
    directory : path
        Created if missing; files are named by ``topic_file_name``.
    topics : iterable of str, optional
        Only these topics (default: every JSON topic).
    start_ns, end_ns : int, optional
        Only messages with ``start_ns <= log_time < end_ns``.
    progress : callable, optional
        Called every few thousand messages and at the end.

    Returns
    -------
    ExportReport
        Files and row counts per topic.

    Raises
    ------
    RecordError
        When the directory cannot be written.

    """
    out_dir = Path(directory)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        msg = f"cannot create {out_dir}: {exc.strerror or exc}"
        raise RecordError(msg) from None
    wanted = set(recording.topics) if topics is None else set(topics)
    skipped = sorted(
        t
        for t in wanted
        if t in recording.topics and recording.topics[t].message_encoding != "json"
    )
    skipped += sorted(f"{t} (not in the file)" for t in wanted if t not in recording.topics)
    exportable = {t for t in wanted if t in recording.topics} - set(skipped)
    total = sum(recording.topics[t].count for t in exportable)
    t0 = recording.start_ns
    sinks: dict[str, _TopicCsv] = {}
    done = 0
    try:
        for message in recording.messages(exportable, start_ns=start_ns, end_ns=end_ns):
            done += 1
            if progress is not None and done % 5000 == 0:
                progress(done, total)
            if message.data is None:
                continue
            row: dict[str, Any] = {}
            _flatten(message.data, "", row)
            sink = sinks.get(message.topic)
            if sink is None:
                sink = _TopicCsv(out_dir / topic_file_name(message.topic), row)
                sinks[message.topic] = sink
            row["log_time_ns"] = message.log_time_ns
            row["t_s"] = f"{(message.log_time_ns - t0) / 1e9:.6f}"
            sink.writer.writerow(row)
            sink.rows += 1
    except OSError as exc:
        msg = f"cannot write CSV to {out_dir}: {exc.strerror or exc}"
        raise RecordError(msg) from None
    finally:
        for sink in sinks.values():
            sink.file.close()
    if progress is not None:
        progress(total, total)
    return ExportReport(
        files={t: s.path for t, s in sinks.items()},
        rows={t: s.rows for t, s in sinks.items()},
        skipped=skipped,
    )
