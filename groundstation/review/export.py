"""CSV of a time range, as bytes for a browser download (or a file).

The rows are written by ``groundstation.record.export_csv`` (the same columns
as ``groundstation export``: ``log_time_ns``, ``t_s`` since the recording's
start, then the message's fields flattened), restricted to the range. One
topic gives one CSV; several give a zip of one CSV per topic.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from groundstation.errors import RecordError
from groundstation.record import export_csv
from groundstation.record.export import topic_file_name
from groundstation.review.timeline import ReviewFile

__all__ = ["RangeExport", "range_csv"]


@dataclass(frozen=True, slots=True)
class RangeExport:
    """A downloadable export: file name, bytes and rows per topic."""

    name: str
    data: bytes
    rows: dict[str, int]


def range_csv(
    review: ReviewFile,
    start_s: float,
    end_s: float,
    topics: Sequence[str] = ("/telemetry",),
) -> RangeExport:
    """Export ``[start_s, end_s)`` of ``topics``.

    Parameters
    ----------
    review : ReviewFile
        The recording.
    start_s, end_s : float
        The range, s since the recording's start.
    topics : sequence of str
        JSON topics of the file; one gives a ``.csv``, more a ``.zip``.

    Returns
    -------
    RangeExport

    Raises
    ------
    RecordError
        Empty range, no topic, or a topic the file does not have.

    """
    if not end_s > start_s:
        msg = f"the range {start_s:g}-{end_s:g} s is empty"
        raise RecordError(msg)
    wanted = list(dict.fromkeys(topics))
    if not wanted:
        msg = "choose at least one topic to export"
        raise RecordError(msg)
    missing = [t for t in wanted if t not in review.recording.topics]
    if missing:
        msg = f"{review.path} has no topic {', '.join(missing)}"
        raise RecordError(msg)
    stem = f"{Path(review.path).stem}_{start_s:.1f}-{end_s:.1f}s"
    with tempfile.TemporaryDirectory(prefix="review-csv-") as tmp:
        with review.io_lock:  # the Recording's file handle is shared with the seeks
            report = export_csv(
                review.recording,
                tmp,
                topics=wanted,
                start_ns=review.to_abs_ns(start_s),
                end_ns=review.to_abs_ns(end_s),
            )
        rows = {t: report.rows.get(t, 0) for t in wanted}
        if len(wanted) == 1:
            path = report.files.get(wanted[0])
            data = path.read_bytes() if path is not None else b""
            return RangeExport(f"{stem}_{topic_file_name(wanted[0])}", data, rows)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for path in report.files.values():
                archive.write(path, path.name)
        return RangeExport(f"{stem}.zip", buf.getvalue(), rows)
