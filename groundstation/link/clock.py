r"""Robot clock to station clock: a running offset + drift fit on the minimum-delay envelope.

Every telemetry frame carries the robot's send time ``t_us`` (MCU clock) and
gets a station receive time. With one-way timestamps only, the receive time is

.. math::

    t_{rx} = a + (1 + \beta)\,t_{robot} + d, \qquad d \ge d_{min}

with an unknown offset :math:`a`, a clock drift :math:`\beta` (an Arduino's
ceramic resonator is good to ~0.5 %, i.e. up to 5000 ppm) and a delay
:math:`d` that is never below the path's minimum. The frames that met the
minimum delay form the lower envelope of :math:`t_{rx} - t_{robot}`; a least
squares line through per-bucket minima (buckets of ``bucket_s`` robot
seconds, over the last ``window_s``) follows that envelope and ignores
queueing bursts, which only ever add delay. A second pass takes the minima of
the residuals of the first line, so that drift inside a bucket does not bias
which frame is picked. Finally the line is lowered onto the lowest residual:
no frame can arrive before it was sent.

The absolute minimum delay is not observable from one-way timestamps, so the
latency this yields is the delay *above the fastest frame of the window*
(on a pty the floor is ~0.1 ms, on a USB adapter ~1 ms).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["ClockFit", "ClockMapping"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ClockMapping:
    """``station_s = robot_s + offset_s + drift * (robot_s - ref_robot_s)``.

    Attributes
    ----------
    offset_s
        Station minus robot time at ``ref_robot_s`` (s), on the minimum-delay envelope.
    drift
        Rate of the station clock relative to the robot clock minus one (dimensionless;
        ``drift * 1e6`` is in ppm).
    ref_robot_s
        Robot time the offset refers to (s).
    points
        Envelope points the fit used (0: no data yet).

    """

    offset_s: float
    drift: float
    ref_robot_s: float
    points: int

    def to_station_s(self, robot_s: FloatArray | float) -> FloatArray | float:
        """Robot time (s) mapped onto the station clock (s)."""
        return robot_s + self.offset_s + self.drift * (robot_s - self.ref_robot_s)


_EMPTY = ClockMapping(offset_s=0.0, drift=0.0, ref_robot_s=0.0, points=0)


class ClockFit:
    """Collects (robot time, station time) pairs and fits the envelope on demand.

    Thread-safe: the link's reader thread calls :meth:`add`, any thread may call
    :meth:`refit`, :meth:`mapping` and :meth:`latencies_s`.

    Parameters
    ----------
    window_s
        How much recent robot time the fit uses (s).
    bucket_s
        Width of one envelope bucket (robot s); one minimum is taken per bucket.
    capacity
        Pairs kept (a ring); at 500 Hz, 65536 pairs are 131 s.

    """

    def __init__(
        self, *, window_s: float = 20.0, bucket_s: float = 0.25, capacity: int = 65536
    ) -> None:
        self._window_s = window_s
        self._bucket_s = bucket_s
        self._capacity = capacity
        self._robot_s = np.zeros(capacity, dtype=np.float64)
        self._station_s = np.zeros(capacity, dtype=np.float64)
        self._count = 0  # total pairs added since the last reset
        self._lock = threading.Lock()
        self._mapping = _EMPTY

    def reset(self) -> None:
        """Forget every pair (after a robot reboot or a jump of the robot clock)."""
        with self._lock:
            self._count = 0
            self._mapping = _EMPTY

    def add(self, robot_s: float, station_s: float) -> None:
        """Record one frame: robot send time and station receive time (both s)."""
        with self._lock:
            i = self._count % self._capacity
            self._robot_s[i] = robot_s
            self._station_s[i] = station_s
            self._count += 1
            if self._mapping.points == 0:
                # Until the first fit: the earliest frame defines the offset.
                self._mapping = ClockMapping(station_s - robot_s, 0.0, robot_s, 0)

    def _recent(self, count: int) -> tuple[FloatArray, FloatArray]:
        """The last ``count`` pairs in arrival order (copies); caller holds the lock."""
        n = min(count, self._count, self._capacity)
        end = self._count % self._capacity
        start = end - n
        if start >= 0:
            return self._robot_s[start:end].copy(), self._station_s[start:end].copy()
        return (
            np.concatenate((self._robot_s[start:], self._robot_s[:end])),
            np.concatenate((self._station_s[start:], self._station_s[:end])),
        )

    def refit(self) -> ClockMapping:
        """Fit the envelope over the window and make it the current mapping."""
        with self._lock:
            robot, station = self._recent(self._capacity)
        if robot.size == 0:
            return self._mapping
        keep = robot >= robot[-1] - self._window_s
        robot, station = robot[keep], station[keep]
        mapping = fit_envelope(robot, station, bucket_s=self._bucket_s)
        with self._lock:
            self._mapping = mapping
        return mapping

    def mapping(self) -> ClockMapping:
        """The mapping of the last fit (or the first-frame offset before any fit)."""
        with self._lock:
            return self._mapping

    def latencies_s(self, since_station_s: float) -> FloatArray:
        """Delays above the envelope (s) of the frames received after ``since_station_s``."""
        with self._lock:
            robot, station = self._recent(self._capacity)
            mapping = self._mapping
        keep = station >= since_station_s
        if not np.any(keep):
            return np.zeros(0, dtype=np.float64)
        mapped = mapping.to_station_s(robot[keep])
        return np.asarray(station[keep] - mapped, dtype=np.float64)


def _bucket_minima(
    robot: FloatArray, values: FloatArray, bucket_s: float
) -> tuple[FloatArray, FloatArray]:
    """Per-bucket minimum of ``values`` and the robot time where it occurred.

    ``robot`` is non-decreasing, so buckets are contiguous runs.
    """
    bucket = np.floor((robot - robot[0]) / bucket_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, bucket[1:] != bucket[:-1]])
    run_id = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, robot.size]))
    # Sorting by (run, value) keeps the runs where they are and puts each run's
    # minimum first.
    order = np.lexsort((values, run_id))
    idx = order[starts]
    return robot[idx], values[idx]


def fit_envelope(robot: FloatArray, station: FloatArray, *, bucket_s: float) -> ClockMapping:
    """Offset + drift line on the lower envelope of ``station - robot`` (see module doc).

    Parameters
    ----------
    robot
        Robot send times (s), non-decreasing.
    station
        Station receive times (s), same length.
    bucket_s
        Envelope bucket width (robot s).

    Returns
    -------
    ClockMapping
        The fitted mapping; with fewer than 3 buckets, drift is 0 and the offset is
        the minimum.

    """
    delay = station - robot
    ref = float(robot[-1])
    bucket_robot, bucket_min = _bucket_minima(robot, delay, bucket_s)
    if bucket_robot.size < 3:
        return ClockMapping(float(np.min(delay)), 0.0, ref, int(bucket_robot.size))
    drift, offset = np.polyfit(bucket_robot - ref, bucket_min, 1)
    # Second pass on the residuals, so the in-bucket pick does not depend on the drift.
    residual = delay - (offset + drift * (robot - ref))
    bucket_robot, bucket_res = _bucket_minima(robot, residual, bucket_s)
    bucket_min = bucket_res + offset + drift * (bucket_robot - ref)
    drift, offset = np.polyfit(bucket_robot - ref, bucket_min, 1)
    # Lower the line onto the fastest frame: nothing arrives before it was sent.
    lowest = float(np.min(delay - (offset + drift * (robot - ref))))
    return ClockMapping(float(offset + lowest), float(drift), ref, int(bucket_robot.size))
