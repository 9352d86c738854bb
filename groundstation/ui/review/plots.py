"""Review charts: the 10 s window around the chosen time, and the whole session.

The window charts are the live UI's four (tilt, gyro and bias, u, J), with
x in seconds from the chosen time (-5 .. +5, the chosen time at 0), the
truth when the file has it, and the compared file's tilt, u and J resampled
onto the same x. Every chart is created once and updated in place; every
update is decimated to the panel's pixel width (``ui.decimate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot

from groundstation.review.compare import resample
from groundstation.review.overview_series import OverviewSeries
from groundstation.review.timeline import FloatArray, Window
from groundstation.ui.decimate import minmax_envelope
from groundstation.ui.plots import CHART_AXES, CHART_PADDING, MAX_POINTS, PANEL_WIDTH_PX

__all__ = ["COLORS", "HALF_WINDOW_S", "OverviewPlots", "ReviewPlots", "WindowData", "window_data"]

HALF_WINDOW_S = 5.0
_RATE_HZ = 500.0  # for bucket alignment only: a wrong guess just moves bucket edges

COLORS = {
    "acc": "#e69f00",
    "kf": "#0072b2",
    "truth": "#999999",
    "gyro": "#009e73",
    "bias": "#d55e00",
    "u": "#cc79a7",
    "J": "#0072b2",
    "cmp": "#d62728",
    "cand": "#d55e00",
}


@dataclass(frozen=True, slots=True)
class _Spec:
    key: str
    title: str
    series: tuple[tuple[str, str], ...]  # (label, colour key)


def _specs(truth: bool, compare: bool) -> tuple[_Spec, ...]:
    tilt = [("accel", "acc"), ("Kalman", "kf")]
    if truth:
        tilt.append(("true", "truth"))
    u = [("u", "u")]
    j = [("J", "J")]
    if compare:
        tilt.append(("Kalman (compare)", "cmp"))
        u.append(("u (compare)", "cmp"))
        j.append(("J (compare)", "cmp"))
    return (
        _Spec("tilt", "Tilt (deg)", tuple(tilt)),
        _Spec("gyro", "Gyro rate and bias (deg/s)", (("gyro", "gyro"), ("bias", "bias"))),
        _Spec("u", "Input u (N)", tuple(u)),
        _Spec("J", "Cost J", tuple(j)),
    )


def _series(spec: _Spec, width: float = 1.25) -> tuple[viser.uplot.Series, ...]:
    out: list[viser.uplot.Series] = [{"label": "s from t"}]
    out += [
        {"label": label, "stroke": COLORS[color], "width": width, "spanGaps": False}
        for label, color in spec.series
    ]
    return tuple(out)


@dataclass(frozen=True, slots=True)
class WindowData:
    """What the window charts show: x (s from the chosen time) and each chart's columns."""

    t_s: float
    x: FloatArray
    columns: dict[str, tuple[FloatArray, ...]]
    first_index: int


def window_data(
    t_s: float, window: Window, compare: Window | None, *, truth: bool, has_compare: bool
) -> WindowData:
    """Columns per chart for a window around ``t_s`` (compare resampled onto its x)."""
    x = window.t_s - t_s
    kf = window.col("kf_angle_deg")
    tilt: list[FloatArray] = [window.col("acc_angle_deg"), kf]
    if truth:
        if window.truth_t_s.size >= 2:
            tilt.append(np.interp(window.t_s, window.truth_t_s, window.truth_phi_deg))
        else:
            tilt.append(kf.copy())
    u: list[FloatArray] = [window.col("u")]
    j: list[FloatArray] = [window.col("J")]
    if has_compare:
        for out, column in ((tilt, "kf_angle_deg"), (u, "u"), (j, "J")):
            if compare is None:
                out.append(np.full(x.shape, np.nan))
            else:
                out.append(resample(compare, column, window.t_s))
    return WindowData(
        t_s,
        x,
        {
            "tilt": tuple(tilt),
            "gyro": (window.col("gyro_rate_dps"), window.col("kf_bias_dps")),
            "u": tuple(u),
            "J": tuple(j),
        },
        round(float(window.t_s[0]) * _RATE_HZ) if window.size else 0,
    )


def _no_nan_only(ys: tuple[FloatArray, ...]) -> tuple[FloatArray, ...]:
    # uPlot's auto range turns an all-NaN series into a blank chart: draw it at 0 instead.
    return tuple(np.zeros_like(y) if y.size and not np.isfinite(y).any() else y for y in ys)


class ReviewPlots:
    """The window charts in a docked panel (shared: every client sees the same time)."""

    def __init__(self, server: viser.ViserServer, *, truth: bool, compare: bool) -> None:
        self.specs = _specs(truth, compare)
        self._truth = truth
        self._compare = compare
        self.panel = server.gui.add_panel()
        self.handles: dict[str, viser.GuiUplotHandle] = {}
        self.updates = 0
        with self.panel.add_tab("Plots", viser.Icon.CHART_LINE):
            for spec in self.specs:
                zeros = np.zeros(2)
                self.handles[spec.key] = server.gui.add_uplot(
                    data=(np.array([-HALF_WINDOW_S, HALF_WINDOW_S]), *([zeros] * len(spec.series))),
                    series=_series(spec),
                    title=spec.title,
                    scales={
                        "x": {
                            "time": False,
                            "auto": False,
                            "range": (-HALF_WINDOW_S, HALF_WINDOW_S),
                        },
                        "y": {"auto": True},
                    },
                    legend={"show": True, "live": False},
                    height=150,
                    axes=CHART_AXES,
                    padding=CHART_PADDING,
                )
        self.overview_tab = self.panel.add_tab("Session", viser.Icon.TIMELINE)
        self.panel.dock_left()
        self.panel.set_width(PANEL_WIDTH_PX)

    def update(self, data: WindowData) -> None:
        """Send one window, decimated (call inside ``server.atomic()``)."""
        if data.x.size < 2:
            return
        for key, ys in data.columns.items():
            d = minmax_envelope(data.x, _no_nan_only(ys), MAX_POINTS, first_index=data.first_index)
            self.handles[key].data = d.as_uplot()
        self.updates += 1


class OverviewPlots:
    """Whole-session charts from the overview attachment (sent once)."""

    def __init__(self, server: viser.ViserServer, tab: viser.GuiTabHandle) -> None:
        self.handles: dict[str, viser.GuiUplotHandle] = {}
        defs = (
            ("tilt", "Tilt envelope per second (deg)", (("min", "kf"), ("max", "acc"))),
            ("J", "J at the end of each second", (("J", "J"),)),
            ("link", "Link: frames/s, lost/s, p99 latency (ms)",
             (("frames/s", "gyro"), ("lost/s", "cmp"), ("p99 ms", "bias"))),
            ("gains", "Applied gains", (("K1", "kf"), ("K2", "bias"))),
        )  # fmt: skip
        with tab:
            self.text = server.gui.add_markdown("")
            for key, title, series in defs:
                spec = _Spec(key, title, series)
                zeros = np.zeros(2)
                self.handles[key] = server.gui.add_uplot(
                    data=(np.array([0.0, 1.0]), *([zeros] * len(series))),
                    series=_series(spec, 1.0),
                    title=title,
                    scales={"x": {"time": False, "auto": True}, "y": {"auto": True}},
                    legend={"show": True, "live": False},
                    height=130,
                    axes=CHART_AXES,
                    padding=CHART_PADDING,
                )

    def show(self, s: OverviewSeries) -> None:
        """Fill the charts (empty groups keep their placeholder)."""
        groups: dict[str, tuple[FloatArray, tuple[FloatArray, ...]]] = {
            "tilt": (s.t_s, (s.angle_min_deg, s.angle_max_deg)),
            "J": (s.t_s, (s.j_last,)),
            "link": (s.link_t_s, (s.frames_per_s, s.lost_per_s, s.latency_p99_ms)),
            "gains": (s.params_t_s, (s.k1, s.k2)),
        }
        for key, (x, ys) in groups.items():
            if x.size < 2:
                continue
            if key == "gains":  # a step line: a few points, no decimation needed
                self.handles[key].data = (x, *ys)
                continue
            d = minmax_envelope(x, ys, MAX_POINTS)
            self.handles[key].data = d.as_uplot()
