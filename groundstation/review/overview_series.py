"""The whole-session overview plots' data, from the ``overview.json`` attachment alone.

Nothing here reads messages: a 1 h file's overview is about 3600 bins and
3600 link samples, which turn into plot columns in milliseconds. Times are
``ReviewFile`` seconds (since the recording's start).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.record import Overview
from groundstation.review.timeline import FloatArray

__all__ = ["OverviewSeries", "overview_series"]


@dataclass(frozen=True, slots=True)
class OverviewSeries:
    """Columns for the overview plots; each group shares its x.

    Attributes
    ----------
    t_s, angle_min_deg, angle_max_deg, j_last, armed : ndarray
        Telemetry bins: tilt envelope, J at each bin's end, 1 where armed.
    link_t_s, frames_per_s, lost_per_s, latency_p99_ms : ndarray
        ``/link`` once a second (losses as increments of the running count).
    params_t_s, k1, k2 : ndarray
        Applied gains as a step line (each change repeated at its time).

    """

    t_s: FloatArray
    angle_min_deg: FloatArray
    angle_max_deg: FloatArray
    j_last: FloatArray
    armed: FloatArray
    link_t_s: FloatArray
    frames_per_s: FloatArray
    lost_per_s: FloatArray
    latency_p99_ms: FloatArray
    params_t_s: FloatArray
    k1: FloatArray
    k2: FloatArray


def _f(values: list[float] | list[int]) -> FloatArray:
    return np.asarray(values, dtype=np.float64)


def overview_series(overview: Overview, offset_s: float, end_s: float) -> OverviewSeries:
    """Plot columns of an overview.

    Parameters
    ----------
    overview : Overview
        ``ReviewFile.overview``.
    offset_s : float
        ``ReviewFile.overview_offset_s()``: where the overview's zero lies.
    end_s : float
        The recording's duration (the gains' step line runs to it).

    Returns
    -------
    OverviewSeries

    """
    tel = overview.telemetry
    link = overview.link
    lost = _f(link.lost)
    lost_per_s = np.diff(lost, prepend=lost[:1]) if lost.size else lost
    # A reconnect restarts the link's counters: no negative loss.
    lost_per_s = np.maximum(lost_per_s, 0.0)
    px: list[float] = []
    k1: list[float] = []
    k2: list[float] = []
    for p in overview.params:
        t = p.t_s + offset_s
        if k1:
            px.append(t)
            k1.append(k1[-1])
            k2.append(k2[-1])
        px.append(t)
        k1.append(p.k1)
        k2.append(p.k2)
    if px:
        px.append(max(end_s, px[-1]))
        k1.append(k1[-1])
        k2.append(k2[-1])
    return OverviewSeries(
        t_s=_f(tel.t_s) + offset_s,
        angle_min_deg=_f(tel.angle_deg_min),
        angle_max_deg=_f(tel.angle_deg_max),
        j_last=_f(tel.J_last),
        armed=np.array([m == "armed" for m in tel.mode], dtype=np.float64),
        link_t_s=_f(link.t_s) + offset_s,
        frames_per_s=_f(link.frames_per_s),
        lost_per_s=lost_per_s,
        latency_p99_ms=_f(link.latency_ms_p99),
        params_t_s=_f(px),
        k1=_f(k1),
        k2=_f(k2),
    )
