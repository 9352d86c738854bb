"""A sequential read of an MCAP file's records that stops quietly at the first bad byte.

Used by salvage and by the reader for unfinished files. ``StreamReader`` with
CRC checks yields records until the data runs out or stops making sense; the
scan records why it stopped and how many bytes were good, instead of raising.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import IO

from mcap.exceptions import EndOfFile
from mcap.records import McapRecord
from mcap.stream_reader import StreamReader

__all__ = ["RecordScan"]

_log = logging.getLogger(__name__)


class RecordScan:
    """Iterate the records of a file; never raises on bad data.

    Parameters
    ----------
    f : binary file
        Positioned at the start of the file.
    size : int
        The file's size (bounds record lengths, so garbage cannot ask for gigabytes).

    Attributes
    ----------
    finished : bool
        The footer and trailing magic were read.
    stop_reason : str or None
        One line: why the scan stopped early.
    good_bytes : int
        Bytes up to the end of the last record read intact.

    """

    def __init__(self, f: IO[bytes], size: int) -> None:
        self._f = f
        self._size = size
        self.finished = False
        self.stop_reason: str | None = None
        self.good_bytes = 0
        self.damaged = False
        """Bad data stopped the scan (not the plain end of a cut file)."""

    def __iter__(self) -> Iterator[McapRecord]:
        reader = StreamReader(self._f, validate_crcs=True, record_size_limit=max(self._size, 1))
        try:
            for record in reader.records:
                self.good_bytes = self._f.tell()
                yield record
        except EndOfFile:
            self.stop_reason = f"the file ends after {self.good_bytes} bytes without a footer"
        except Exception as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.stop_reason = f"bad data after byte {self.good_bytes}: {text}"
            self.damaged = True
            _log.debug("scan stopped", exc_info=True)
        else:
            self.finished = True
            self.good_bytes = self._size
