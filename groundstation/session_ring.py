"""Ring buffers of every telemetry field, for plots.

One float64 row per frame in a column-major ring (each field's history is
contiguous, so a window of one field is one or two slices), plus the
station receive time as int64 ns. float64 holds every wire type exactly
(u32/i32 counts and f32 values). A window is copied out under the lock:
a few fields over 10 s at 500 Hz are ~40 kB, microseconds.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import msgspec
import numpy as np
import numpy.typing as npt

from protocol.messages import Telemetry

__all__ = ["TELEMETRY_COLUMNS", "TelemetryRing", "TelemetryWindow"]

TELEMETRY_COLUMNS: tuple[str, ...] = ("seq", *Telemetry.__struct_fields__)
"""Columns of the ring: the frame's sequence number, then every TELEMETRY field."""

_INDEX = {name: i for i, name in enumerate(TELEMETRY_COLUMNS)}


@dataclass(frozen=True, slots=True)
class TelemetryWindow(Mapping[str, npt.NDArray[np.float64]]):
    """A time window of telemetry, oldest first: ``window["kf_angle_deg"]``.

    Attributes
    ----------
    t_ns
        Station receive time of each row (ns since the Unix epoch).
    t_s
        The same relative to the newest row of the window (s, <= 0).
    columns
        Field name -> values (float64 copies).

    """

    t_ns: npt.NDArray[np.int64]
    t_s: npt.NDArray[np.float64]
    columns: Mapping[str, npt.NDArray[np.float64]]

    def __getitem__(self, name: str) -> npt.NDArray[np.float64]:
        return self.columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def __len__(self) -> int:
        return len(self.columns)

    @property
    def rows(self) -> int:
        """Number of samples."""
        return int(self.t_ns.size)


class TelemetryRing:
    """The last ``capacity`` telemetry frames; thread-safe.

    Parameters
    ----------
    capacity
        Rows kept (65536: 131 s at 500 Hz, 65 s at 1 kHz).

    """

    def __init__(self, capacity: int = 65536) -> None:
        self._capacity = capacity
        self._data = np.zeros((len(TELEMETRY_COLUMNS), capacity), dtype=np.float64)
        self._t_ns = np.zeros(capacity, dtype=np.int64)
        self._count = 0
        self._lock = threading.Lock()

    @property
    def capacity(self) -> int:
        """Rows kept."""
        return self._capacity

    def __len__(self) -> int:
        return min(self._count, self._capacity)

    def append(self, t_ns: int, seq: int, telemetry: Telemetry) -> None:
        """Store one frame received at ``t_ns``."""
        with self._lock:
            i = self._count % self._capacity
            column = self._data[:, i]
            column[0] = seq
            column[1:] = msgspec.structs.astuple(telemetry)
            self._t_ns[i] = t_ns
            self._count += 1

    def clear(self) -> None:
        """Forget every row."""
        with self._lock:
            self._count = 0

    def window(
        self,
        duration_s: float,
        fields: Sequence[str] | None = None,
        *,
        max_points: int | None = None,
    ) -> TelemetryWindow:
        """The rows received in the last ``duration_s`` before the newest one.

        Parameters
        ----------
        duration_s
            Length of the window (s of station time).
        fields
            Columns to copy (default: all of :data:`TELEMETRY_COLUMNS`).
        max_points
            Keep every n-th row so that at most this many remain (plain decimation;
            the newest row is always kept).

        Raises
        ------
        KeyError
            For a field that is not a telemetry column.

        """
        names = tuple(TELEMETRY_COLUMNS if fields is None else fields)
        rows = np.array([_INDEX[name] for name in names], dtype=np.int64)  # KeyError: early
        with self._lock:
            n = min(self._count, self._capacity)
            end = self._count % self._capacity
            if n == 0:
                t_ns = np.zeros(0, dtype=np.int64)
                data = np.zeros((rows.size, 0), dtype=np.float64)
            else:
                # Oldest first: [end, capacity) then [0, end) once the ring has wrapped.
                segments = [(end, self._capacity), (0, end)] if n == self._capacity else [(0, n)]
                cutoff = int(self._t_ns[(end - 1) % self._capacity]) - int(duration_s * 1e9)
                pieces = []
                for a, b in segments:
                    if b > a and self._t_ns[b - 1] >= cutoff:
                        first = a + int(np.searchsorted(self._t_ns[a:b], cutoff, side="left"))
                        pieces.append((first, b))
                t_ns = np.concatenate([self._t_ns[a:b] for a, b in pieces])
                data = np.concatenate([self._data[rows, a:b] for a, b in pieces], axis=1)
        if max_points is not None and t_ns.size > max_points > 0:
            step = -(-t_ns.size // max_points)
            # Count back from the newest row, so that it is always kept.
            t_ns = np.ascontiguousarray(t_ns[::-1][::step][::-1])
            data = np.ascontiguousarray(data[:, ::-1][:, ::step][:, ::-1])
        t_s = (t_ns - t_ns[-1]).astype(np.float64) * 1e-9 if t_ns.size else np.zeros(0)
        return TelemetryWindow(
            t_ns=t_ns, t_s=t_s, columns={name: data[k] for k, name in enumerate(names)}
        )
