"""The live plots: 10 s rolling uPlot charts, decimated to their pixel width.

Five charts in one panel of known width, so "no more points than pixels" is
a number, not a guess: tilt (accelerometer, Kalman, and the truth in
simulation), gyro rate and estimated bias, the input u, J(t) with the
optimal cost x0'Px0 from the arming state for reference, and the wheel
position x with its rate x_dot from the encoders (and the true x in
simulation), what position hold holds, with the setpoint it holds (where
the hold began plus the nudges; without a hold the dashed line lies on x).
Each chart is created once and updated in place by assigning ``.data``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot

from groundstation.ui.decimate import minmax_envelope
from groundstation.ui.live_model import FloatArray, Window

WINDOW_S = 10.0
PANEL_WIDTH_PX = 460
#: The y axis's width: uPlot's fixed default (50 px, 15 of them for its tick and
#: gap) clipped the first characters of a long value, "-2.575" drawn as "2.575".
#: 76 px hold ten characters of the 12 px font ("-1,250,000", "-0.00025").
Y_AXIS_PX = 76
#: uPlot puts the top value's label centred on the plot's top edge; viser's padding
#: above it is 0, which cut that label in half. Half the font's height and a margin.
PAD_TOP_PX = 8
#: viser's right padding, kept.
PAD_RIGHT_PX = 24
# The y axis, the paddings and the panel's own margins leave about this many pixels of data.
MAX_POINTS = PANEL_WIDTH_PX - Y_AXIS_PX - PAD_RIGHT_PX - 20

#: The axes and paddings of every chart, live and review (``add_uplot(axes=, padding=)``).
#: Given axes, viser draws their ticks in the text's colour; these keep the grid's.
_TICKS_STROKE = "#e9ecef"
CHART_AXES: tuple[viser.uplot.Axis, ...] = (
    {"ticks": {"stroke": _TICKS_STROKE}},
    {"size": Y_AXIS_PX, "gap": 4, "ticks": {"size": 5, "stroke": _TICKS_STROKE}},
)
CHART_PADDING = (PAD_TOP_PX, PAD_RIGHT_PX, 0, 0)


_COLORS = {
    "acc": "#e69f00",
    "kf": "#0072b2",
    "truth": "#999999",
    "gyro": "#009e73",
    "bias": "#d55e00",
    "u": "#cc79a7",
    "J": "#0072b2",
    "Jopt": "#999999",
    "x": "#0072b2",
    "xdot": "#009e73",
    "setpoint": "#d55e00",
}
_DASHED = {"setpoint": (6.0, 4.0)}


@dataclass(frozen=True, slots=True)
class _Chart:
    key: str
    title: str
    unit: str
    labels: tuple[str, ...]
    colors: tuple[str, ...]


_TILT_SIM = _Chart("tilt", "Tilt", "deg", ("accel", "Kalman", "true"), ("acc", "kf", "truth"))
_X_SIM = _Chart(
    "x",
    "Position",
    "m, m/s",
    ("x (m)", "x_dot (m/s)", "setpoint (m)", "true x (m)"),
    ("x", "xdot", "setpoint", "truth"),
)
CHARTS = (
    _Chart("tilt", "Tilt", "deg", ("accel", "Kalman"), ("acc", "kf")),
    _Chart("gyro", "Gyro rate and bias", "deg/s", ("gyro", "bias"), ("gyro", "bias")),
    _Chart("u", "Input u", "N", ("u",), ("u",)),
    _Chart("J", "Cost J", "-", ("J", "x0'Px0 at arm"), ("J", "Jopt")),
    _Chart(
        "x",
        "Position",
        "m, m/s",
        ("x (m)", "x_dot (m/s)", "setpoint (m)"),
        ("x", "xdot", "setpoint"),
    ),
)


class LivePlots:
    """The shared plot panel (``server.gui``: every client sees the same charts)."""

    def __init__(self, server: viser.ViserServer, *, sim: bool = False) -> None:
        self._sim = sim
        self._panel = server.gui.add_panel()
        self._handles: dict[str, viser.GuiUplotHandle] = {}
        self.updates = 0
        empty = np.zeros(2)
        with self._panel.add_tab("Plots", viser.Icon.CHART_LINE):
            for chart in (_TILT_SIM, *CHARTS[1:-1], _X_SIM) if sim else CHARTS:
                series: list[viser.uplot.Series] = [{"label": "t (s)"}]
                for lab, c in zip(chart.labels, chart.colors, strict=True):
                    one: viser.uplot.Series = {
                        "label": lab,
                        "stroke": _COLORS[c],
                        "width": 1.25,
                        "spanGaps": False,
                    }
                    if c in _DASHED:
                        one["dash"] = _DASHED[c]
                    series.append(one)
                self._handles[chart.key] = server.gui.add_uplot(
                    data=(np.array([-WINDOW_S, 0.0]), *([empty] * len(chart.labels))),
                    series=tuple(series),
                    title=f"{chart.title} ({chart.unit})",
                    scales={
                        "x": {"time": False, "auto": False, "range": (-WINDOW_S, 0.0)},
                        "y": {"auto": True},
                    },
                    legend={"show": True, "live": False},
                    height=150,
                    axes=CHART_AXES,
                    padding=CHART_PADDING,
                )
        self._panel.dock_left()
        self._panel.set_width(PANEL_WIDTH_PX)

    @property
    def handles(self) -> dict[str, viser.GuiUplotHandle]:
        """The chart handles by key (``tilt``, ``gyro``, ``u``, ``J``, ``x``)."""
        return self._handles

    def update(self, window: Window, j_opt: float | None, setpoint_m: float | None = None) -> None:
        """Send the last 10 s, decimated (call inside ``server.atomic()``).

        ``setpoint_m``: the position-hold setpoint in the plot's x (m), None without a
        hold (the line then follows x: uPlot cannot take NaN for a gap).
        """
        if window.size < 2:
            return
        t = window.col("t_s")
        x = t - t[-1]
        kf = window.col("kf_angle_deg")
        tilt: tuple[FloatArray, ...] = (window.col("acc_angle_deg"), kf)
        x_m = window.col("x_m")
        setpoint = x_m.copy() if setpoint_m is None else np.full_like(t, setpoint_m)
        position: tuple[FloatArray, ...] = (x_m, window.col("x_dot_mps"), setpoint)
        if self._sim:
            tilt = (*tilt, _resample(window.truth_t_s, window.truth_phi_deg, t, kf))
            position = (*position, _resample(window.truth_t_s, window.truth_x_m, t, x_m))
        # uPlot's auto range turns NaN into an empty chart: 0 until the first ARM.
        j_ref = np.full_like(t, 0.0 if j_opt is None else j_opt)
        series: dict[str, tuple[FloatArray, ...]] = {
            "tilt": tilt,
            "gyro": (window.col("gyro_rate_dps"), window.col("kf_bias_dps")),
            "u": (window.col("u"),),
            "J": (window.col("J"), j_ref),
            "x": position,
        }
        for key, ys in series.items():
            d = minmax_envelope(x, ys, MAX_POINTS, first_index=window.first_index)
            self._handles[key].data = d.as_uplot()
        self.updates += 1


def _resample(
    t_src: FloatArray, y_src: FloatArray, t: FloatArray, fallback: FloatArray
) -> FloatArray:
    """``y_src`` at the times ``t``, held flat past its ends.

    Before the first truth sample there is nothing to draw, and uPlot cannot
    take NaN (its auto range becomes NaN and the chart goes blank), so the
    line follows ``fallback`` (the estimate) until truth arrives.
    """
    if t_src.size < 2:
        return fallback.copy()
    order = np.argsort(t_src, kind="stable")
    out: FloatArray = np.interp(t, t_src[order], y_src[order])
    return out


LagProbe = Callable[[], float]


class ClientLag:
    """How far behind the slowest connected browser is, in seconds.

    Reads viser's per-connection consumption cursors (a private attribute of
    viser 1.1.1's broadcast buffer); if the attribute is missing in another
    version, the lag reads 0 and the rate simply stays at its maximum.
    """

    def __init__(self, server: viser.ViserServer) -> None:
        self._buffer = getattr(getattr(server, "_websock_server", None), "_broadcast_buffer", None)
        self._marks: list[tuple[int, float]] = []

    def mark(self, t_s: float) -> None:
        """Note that everything queued so far was queued at ``t_s`` (after a batch)."""
        buf = self._buffer
        if buf is None:
            return
        self._marks.append((int(buf.message_counter) - 1, t_s))
        if len(self._marks) > 256:
            del self._marks[:128]

    def lag_s(self, t_s: float) -> float:
        """Age of the oldest marked batch that some client has not taken yet."""
        buf = self._buffer
        if buf is None or not self._marks:
            return 0.0
        cursors = dict(getattr(buf, "generator_cursors", {}))
        if not cursors:
            return 0.0
        slowest = min(cursors.values())
        # Drop marks every client has passed.
        while self._marks and self._marks[0][0] <= slowest:
            self._marks.pop(0)
        if not self._marks:
            return 0.0
        return max(0.0, t_s - self._marks[0][1])
