"""Min/max envelope decimation for browser plots (pure numpy, no viser).

A plot that is W pixels wide cannot show more than W distinct x positions, so
sending more points only costs bandwidth and the browser's main thread
(VISER-NOTES.md: software rendering saturates on 1000-point plots). Each
bucket of consecutive samples is replaced by its minimum and its maximum, in
the order they occurred, so spikes survive decimation (a plain stride would
drop them). All series share the decimated x, as uPlot requires.

Buckets are aligned to an absolute sample index (``first_index``), not to the
start of the window: when the window slides by a few samples, every complete
bucket keeps exactly the same content and the plot does not shimmer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Decimated:
    """A decimated window: shared x and one y array per series, all the same length."""

    x: FloatArray
    ys: tuple[FloatArray, ...]
    bucket_size: int

    def as_uplot(self) -> tuple[FloatArray, ...]:
        """The ``(x, y1, y2, ...)`` tuple that ``GuiUplotHandle.data`` takes."""
        return (self.x, *self.ys)


def minmax_envelope(
    x: npt.ArrayLike,
    ys: tuple[npt.ArrayLike, ...],
    max_points: int,
    *,
    first_index: int = 0,
) -> Decimated:
    """Reduce samples to at most ``max_points`` points per series, keeping extremes.

    Parameters
    ----------
    x : array_like, shape (n,)
        Sample times, non-decreasing (s).
    ys : tuple of array_like, each shape (n,)
        The series sharing ``x``. NaN marks a missing sample; a bucket that is
        all NaN stays NaN (uPlot draws a gap).
    max_points : int
        Upper bound on the output length, e.g. the plot's width in pixels (>= 2).
    first_index : int
        Absolute index of ``x[0]`` in the stream; buckets start at multiples of
        the bucket size in that index so that they do not move as the window slides.

    Returns
    -------
    Decimated
        With ``len(x) <= max_points``. For each bucket two points: x at the first
        and the last sample of the bucket, and per series (min, max) or (max, min)
        in the order in which the extremes occurred. Input short enough is
        returned unchanged (as float64 copies).

    """
    if max_points < 2:
        msg = f"max_points must be at least 2, got {max_points}"
        raise ValueError(msg)
    xa = np.asarray(x, dtype=np.float64)
    ya = [np.asarray(y, dtype=np.float64) for y in ys]
    n = xa.shape[0]
    for y in ya:
        if y.shape != xa.shape:
            msg = f"every series must have the shape of x {xa.shape}, got {y.shape}"
            raise ValueError(msg)
    if n <= max_points:
        return Decimated(xa.copy(), tuple([y.copy() for y in ya]), 1)

    # Buckets of b samples, aligned to absolute index multiples of b. The partial
    # buckets at both ends make the count up to ceil(n/b) + 1; pick b so that
    # 2 points per bucket fit in max_points.
    n_buckets_max = max_points // 2
    b = max(2, -(-n // max(1, n_buckets_max - 1)))
    starts = _bucket_starts(n, b, first_index)
    while starts.size > n_buckets_max:
        b += 1
        starts = _bucket_starts(n, b, first_index)
    ends = np.append(starts[1:], n)  # exclusive

    x_out = np.empty(2 * starts.size)
    x_out[0::2] = xa[starts]
    x_out[1::2] = xa[ends - 1]
    # A list first: CPython 3.11's tuple(generator) resizes a tuple that gc.get_objects()
    # in another thread can see, and then raises SystemError (seen in the 30-min soak).
    out = tuple([_envelope(y, starts, ends, b) for y in ya])
    return Decimated(x_out, out, b)


def _bucket_starts(n: int, b: int, first_index: int) -> npt.NDArray[np.intp]:
    """Bucket start offsets: 0, then every offset whose absolute index is a multiple of b."""
    lead = (-first_index) % b or b
    return np.concatenate((np.zeros(1, dtype=np.intp), np.arange(lead, n, b, dtype=np.intp)))


def _envelope(
    y: FloatArray, starts: npt.NDArray[np.intp], ends: npt.NDArray[np.intp], b: int
) -> FloatArray:
    """(first extreme, second extreme) per bucket, vectorised via a padded 2-D view."""
    n_b = starts.size
    # Pad every bucket to b samples with NaN so one reshape gives a (n_b, b) view.
    grid = np.full((n_b, b), np.nan)
    lengths = ends - starts
    cols = np.arange(b)
    mask = cols[None, :] < lengths[:, None]
    rows = np.repeat(np.arange(n_b), lengths)
    grid[rows, (np.arange(y.size) - np.repeat(starts, lengths))] = y
    # fmin/fmax ignore NaN without warnings (nanmin warns on all-NaN buckets,
    # and warnings are errors in the test suite).
    lo = np.fmin.reduce(grid, axis=1)
    hi = np.fmax.reduce(grid, axis=1)
    finite = mask & ~np.isnan(grid)
    i_lo = np.argmin(np.where(finite, grid, np.inf), axis=1)
    i_hi = np.argmax(np.where(finite, grid, -np.inf), axis=1)
    first_is_min = i_lo <= i_hi
    out = np.empty(2 * n_b)
    out[0::2] = np.where(first_is_min, lo, hi)
    out[1::2] = np.where(first_is_min, hi, lo)
    return out
