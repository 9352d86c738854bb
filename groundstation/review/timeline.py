"""A recording with a time index: seek to any time, read windows for the plots.

Times here are seconds since the recording's first message (``t_s``), on the
station's clock (MCAP ``log_time``). The summary and the whole-session
overview come from ``open_recording`` at once (summary section and the
``overview.json`` attachment); per-frame data is read on demand:

- ``frame_at(t_s)`` (seek): the telemetry frame nearest ``t_s``, read from a
  narrow range around it, so it decompresses one chunk (rarely two) however
  large the file is.
- ``window(start_s, end_s)``: every frame in a range, assembled from cached
  one-second buckets, so playback and small slider moves only read the
  buckets that are new (an LRU keeps ``cache_buckets`` of them).

``Recording`` shares one file handle, so reads are serialised by a lock: the
UI calls in from viser's thread pool.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Final, Self

import numpy as np
import numpy.typing as npt

from groundstation.errors import RecordError
from groundstation.record import Overview, Recording, SessionSummary, open_recording, summarize

__all__ = [
    "BUCKET_S",
    "MODE_CODES",
    "Frame",
    "ReviewFile",
    "Window",
    "open_review",
]

_log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int8]

BUCKET_S: Final = 1.0
"""Width of one cached read (s): about one MCAP chunk of a live recording."""
SEEK_HALF_WIDTH_S: Final = 0.05
"""A seek reads ``t +- this``: at 500 Hz, 50 frames either side of the nearest one."""
_NS: Final = 1_000_000_000
_U32: Final = 1 << 32

MODE_CODES: Final[dict[str, int]] = {
    "disarmed": 0,
    "calibrating": 1,
    "ready": 2,
    "armed": 3,
    "fault": 4,
}
"""``/telemetry`` ``mode`` strings as small integers (``protocol.spec.Mode``); -1: unknown."""
MODE_NAMES: Final[dict[int, str]] = {v: k for k, v in MODE_CODES.items()}

TELEMETRY_COLUMNS: Final = (
    "acc_angle_deg",
    "gyro_rate_dps",
    "kf_angle_deg",
    "kf_bias_dps",
    "u",
    "J",
    "x_m",
)
"""The ``/telemetry`` fields a window holds (besides time, MCU time and mode)."""


def _empty() -> FloatArray:
    return np.zeros(0, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class Window:
    """Every frame in a time range, as columns.

    Attributes
    ----------
    t_s : ndarray
        Station time of each ``/telemetry`` frame, s since the recording's start.
    t_mcu_s : ndarray
        The robot's clock (``t_mcu_us``, unwrapped past 2^32 us), s.
    columns : dict of str to ndarray
        ``TELEMETRY_COLUMNS``, one value per frame (NaN where a frame lacks it).
    mode : ndarray of int8
        ``MODE_CODES`` per frame.
    truth_t_s, truth_phi_deg, truth_x_m : ndarray
        ``/sim/truth`` samples in the range (empty for a real robot).

    """

    start_s: float
    end_s: float
    t_s: FloatArray
    t_mcu_s: FloatArray
    columns: dict[str, FloatArray]
    mode: IntArray
    truth_t_s: FloatArray = field(default_factory=_empty)
    truth_phi_deg: FloatArray = field(default_factory=_empty)
    truth_x_m: FloatArray = field(default_factory=_empty)

    @property
    def size(self) -> int:
        """Number of telemetry frames."""
        return int(self.t_s.size)

    def col(self, name: str) -> FloatArray:
        """One telemetry column by name."""
        return self.columns[name]

    def shifted(self, offset_s: float) -> Window:
        """The same data with every station time moved by ``offset_s`` (compare overlays)."""
        return Window(
            self.start_s + offset_s,
            self.end_s + offset_s,
            self.t_s + offset_s,
            self.t_mcu_s,
            self.columns,
            self.mode,
            self.truth_t_s + offset_s,
            self.truth_phi_deg,
            self.truth_x_m,
        )


@dataclass(frozen=True, slots=True)
class Frame:
    """The state at one instant: the nearest telemetry frame (and truth sample)."""

    t_s: float
    """Station time of the frame found (s since the start); NaN when there is none."""
    values: dict[str, float]
    mode: str
    truth_phi_deg: float | None = None
    truth_x_m: float | None = None

    @property
    def found(self) -> bool:
        """A frame exists near the asked time."""
        return not math.isnan(self.t_s)


def _concat(parts: list[Window], start_s: float, end_s: float) -> Window:
    """Join buckets and cut to ``[start_s, end_s)``."""
    if not parts:
        return Window(
            start_s,
            end_s,
            _empty(),
            _empty(),
            {c: _empty() for c in TELEMETRY_COLUMNS},
            np.zeros(0, dtype=np.int8),
        )
    t = np.concatenate([p.t_s for p in parts])
    keep = (t >= start_s) & (t < end_s)
    mcu_s = _unwrap_us(np.concatenate([p.t_mcu_s for p in parts])[keep]) * 1e-6
    tt = np.concatenate([p.truth_t_s for p in parts])
    keep_truth = (tt >= start_s) & (tt < end_s)
    return Window(
        start_s,
        end_s,
        t[keep],
        mcu_s,
        {c: np.concatenate([p.columns[c] for p in parts])[keep] for c in TELEMETRY_COLUMNS},
        np.concatenate([p.mode for p in parts])[keep],
        tt[keep_truth],
        np.concatenate([p.truth_phi_deg for p in parts])[keep_truth],
        np.concatenate([p.truth_x_m for p in parts])[keep_truth],
    )


def _unwrap_us(raw_us: FloatArray) -> FloatArray:
    """The robot's u32 microsecond clock, unwrapped: a step back by more than 2^31 is a wrap."""
    if raw_us.size < 2:
        return raw_us.copy()
    steps = np.diff(raw_us)
    wraps = np.cumsum(np.where(steps < -(_U32 / 2), float(_U32), 0.0))
    out: FloatArray = raw_us.copy()
    out[1:] += wraps
    return out


def _number(data: dict[str, Any], key: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)


class ReviewFile:
    """A recording opened for review (use ``open_review``).

    Parameters
    ----------
    recording : Recording
        An open recording; closed with this object.
    cache_buckets : int
        One-second buckets kept in memory (about 50 kB each at 500 Hz).

    Attributes
    ----------
    recording : Recording
        The underlying file (topics, notes, metadata).
    overview : Overview or None
        The whole-session overview (attachment, or rebuilt for old files).
    duration_s : float
        From the first to the last message.

    """

    def __init__(self, recording: Recording, *, cache_buckets: int = 64) -> None:
        self.recording = recording
        self.t0_ns = recording.start_ns
        self.duration_s = recording.duration_s
        self.overview: Overview | None = recording.overview
        self._summary: SessionSummary | None = None
        self._lock = threading.Lock()
        self._cache: OrderedDict[int, Window] = OrderedDict()
        self._cache_buckets = max(2, cache_buckets)
        self._has_truth = "/sim/truth" in recording.topics
        self._topics = ["/telemetry", "/sim/truth"] if self._has_truth else ["/telemetry"]
        self.reads = 0
        """Ranges read from the file (tests check that the cache works)."""

    # -- summary -----------------------------------------------------------------------------

    @property
    def path(self) -> os.PathLike[str]:
        """The file."""
        return self.recording.path

    @property
    def has_telemetry(self) -> bool:
        """The file has a ``/telemetry`` topic."""
        return "/telemetry" in self.recording.topics

    @property
    def has_truth(self) -> bool:
        """The file has ``/sim/truth`` (a simulated robot)."""
        return self._has_truth

    @property
    def io_lock(self) -> threading.Lock:
        """Held while the file is read; take it to read ``recording`` directly."""
        return self._lock

    def summary(self) -> SessionSummary:
        """What ``groundstation inspect`` prints (computed once)."""
        with self._lock:
            if self._summary is None:
                self._summary = summarize(self.recording)
                self.overview = self.recording.overview
            return self._summary

    def to_abs_ns(self, t_s: float) -> int:
        """Station time (ns since the Unix epoch) of ``t_s``."""
        return self.t0_ns + round(t_s * _NS)

    def to_t_s(self, abs_ns: int) -> float:
        """Seconds since the recording's start of a station time."""
        return (abs_ns - self.t0_ns) / _NS

    def overview_offset_s(self) -> float:
        """``t_s`` of the overview's own zero (its ``t0_ns``: its first message)."""
        if self.overview is None or not self.overview.t0_ns:
            return 0.0
        return self.to_t_s(self.overview.t0_ns)

    # -- reading -----------------------------------------------------------------------------

    def _read(self, start_s: float, end_s: float) -> Window:
        """Read ``[start_s, end_s)`` from the file (lock held)."""
        self.reads += 1
        t: list[float] = []
        mcu: list[float] = []
        cols: dict[str, list[float]] = {c: [] for c in TELEMETRY_COLUMNS}
        modes: list[int] = []
        tt: list[float] = []
        tphi: list[float] = []
        tx: list[float] = []
        t0 = self.t0_ns
        names = TELEMETRY_COLUMNS
        columns = [cols[c] for c in names]
        modes_get = MODE_CODES.get
        for message in self.recording.messages(
            self._topics, start_ns=self.to_abs_ns(start_s), end_ns=self.to_abs_ns(end_s)
        ):
            data = message.data
            if data is None:
                continue
            ts = (message.log_time_ns - t0) / _NS
            if message.topic == "/telemetry":
                try:
                    # The fast path: every field present and numeric, as the recorder writes.
                    row = [float(data[c]) for c in names]
                    us = float(data["t_mcu_us"])
                except (KeyError, TypeError, ValueError):
                    row = [_number(data, c) for c in names]
                    us = _number(data, "t_mcu_us")
                t.append(ts)
                mcu.append(us)
                for column, value in zip(columns, row, strict=True):
                    column.append(value)
                modes.append(modes_get(str(data.get("mode")), -1))
            else:
                tt.append(ts)
                tphi.append(_number(data, "phi_deg"))
                tx.append(_number(data, "x_m"))
        return Window(
            start_s,
            end_s,
            np.array(t, dtype=np.float64),
            np.array(mcu, dtype=np.float64),  # raw us, unwrapped by _concat
            {c: np.array(v, dtype=np.float64) for c, v in cols.items()},
            np.array(modes, dtype=np.int8),
            np.array(tt, dtype=np.float64),
            np.array(tphi, dtype=np.float64),
            np.array(tx, dtype=np.float64),
        )

    def _bucket(self, k: int) -> Window:
        cached = self._cache.get(k)
        if cached is not None:
            self._cache.move_to_end(k)
            return cached
        bucket = self._read(k * BUCKET_S, (k + 1) * BUCKET_S)
        self._cache[k] = bucket
        while len(self._cache) > self._cache_buckets:
            self._cache.popitem(last=False)
        return bucket

    def window(self, start_s: float, end_s: float) -> Window:
        """Every telemetry frame (and truth sample) with ``start_s <= t_s < end_s``.

        Parameters
        ----------
        start_s, end_s : float
            The range, s since the recording's start (clipped to the recording).

        Returns
        -------
        Window
            Columns in time order (file order for an unfinished file).

        """
        if not (math.isfinite(start_s) and math.isfinite(end_s)):
            msg = f"window [{start_s}, {end_s}) is not finite"
            raise RecordError(msg)
        lo = max(start_s, 0.0)
        hi = min(end_s, self.duration_s + 1e-9)
        if hi <= lo:
            return _concat([], start_s, end_s)
        first = math.floor(lo / BUCKET_S)
        last = math.floor(hi / BUCKET_S)
        if hi == last * BUCKET_S:
            last -= 1
        with self._lock:
            parts = [self._bucket(k) for k in range(first, last + 1)]
        return _concat(parts, start_s, end_s)

    def cached_buckets(self) -> list[int]:
        """Bucket numbers in the cache (oldest first)."""
        with self._lock:
            return list(self._cache)

    def frame_at(self, t_s: float) -> Frame:
        """Seek: the telemetry frame nearest ``t_s`` (and the truth sample nearest it).

        Reads ``t_s +- SEEK_HALF_WIDTH_S`` (a cached bucket when there is one),
        widening to the whole bucket if that range holds no frame.
        """
        t_s = min(max(t_s, 0.0), self.duration_s)
        k = math.floor(t_s / BUCKET_S)
        with self._lock:
            cached = self._cache.get(k)
            if cached is None:
                cached = self._read(t_s - SEEK_HALF_WIDTH_S, t_s + SEEK_HALF_WIDTH_S)
                if cached.size == 0:
                    cached = self._bucket(k)
        w = cached
        if w.size == 0:
            return Frame(math.nan, {}, "unknown")
        i = int(np.clip(np.searchsorted(w.t_s, t_s), 1, w.size - 1)) if w.size > 1 else 0
        if w.size > 1 and abs(w.t_s[i - 1] - t_s) <= abs(w.t_s[i] - t_s):
            i -= 1
        values = {c: float(w.columns[c][i]) for c in TELEMETRY_COLUMNS}
        # A raw read keeps t_mcu_us as recorded (mod 2^32); only windows unwrap it.
        values["t_mcu_s"] = float(w.t_mcu_s[i]) * 1e-6
        truth_phi = truth_x = None
        if w.truth_t_s.size:
            j = int(np.argmin(np.abs(w.truth_t_s - w.t_s[i])))
            truth_phi = float(w.truth_phi_deg[j])
            truth_x = float(w.truth_x_m[j])
        return Frame(
            float(w.t_s[i]),
            values,
            MODE_NAMES.get(int(w.mode[i]), "unknown"),
            truth_phi,
            truth_x,
        )

    # -- lifetime ----------------------------------------------------------------------------

    def close(self) -> None:
        """Release the file."""
        with self._lock:
            self._cache.clear()
            self.recording.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def open_review(path: str | os.PathLike[str], *, cache_buckets: int = 64) -> ReviewFile:
    """Open a recording for review.

    Parameters
    ----------
    path : path
        An MCAP file (finished, unfinished, salvaged or foreign).
    cache_buckets : int
        One-second buckets kept in memory.

    Returns
    -------
    ReviewFile
        Close it (or use ``with``).

    Raises
    ------
    RecordError
        One line: missing, empty or not MCAP.

    """
    return ReviewFile(open_recording(path), cache_buckets=cache_buckets)
