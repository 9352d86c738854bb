"""The review page: timeline, 3D pose, window plots, session, compare, what-if, export.

One thread (:meth:`ReviewApp._run`, 30 Hz) renders what the chosen time
shows: the pose at once after a seek (one chunk read), the window plots at
up to ``PLOT_HZ``, slower when a browser falls behind (the live UI's
``RateGovernor`` on viser's send queue; a cold 10 s window reads ten
buckets, playback reads one new bucket a second). Controls are shared
(``server.gui``): a review has no robot to protect, and every tab looks at
the same time. Every value a client sends is checked here (widget min/max
are display-only, VISER-NOTES.md).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any, Final

import numpy as np
import viser

from groundstation.design.kalman_preview import PAPER_KALMAN_TUNING, KalmanTuning
from groundstation.errors import GroundstationError
from groundstation.review import (
    CompareAlignment,
    ReviewFile,
    TimelineEvent,
    aligned_window,
    range_csv,
    timeline_events,
    what_if,
)
from groundstation.review.compare import first_release_s
from groundstation.review.overview_series import overview_series
from groundstation.review.png import PlotSeries, plot_png
from groundstation.review.whatif import MAX_WHATIF_S
from groundstation.robot.geometry import recorded_geometry
from groundstation.ui.decimate import minmax_envelope
from groundstation.ui.plots import CHART_AXES, CHART_PADDING, MAX_POINTS, ClientLag
from groundstation.ui.rate import RateGovernor
from groundstation.ui.review.plots import (
    COLORS,
    HALF_WINDOW_S,
    OverviewPlots,
    ReviewPlots,
    WindowData,
    window_data,
)
from groundstation.ui.robot3d import Pose, RobotScene

__all__ = ["SPEEDS", "ReviewApp"]

logger = logging.getLogger(__name__)

TICK_HZ: Final = 30.0
PLOT_HZ: Final = 5.0
SPEEDS: Final = ("0.25x", "0.5x", "1x", "2x", "5x", "10x")
_NO_EVENTS: Final = "(no events)"


def _set(handle: Any, value: float) -> None:
    """Set a widget's value from the server (fires its on_update with ``client=None``)."""
    handle.value = value


def _speed(label: str) -> float:
    try:
        return float(label.rstrip("x"))
    except ValueError:
        return 1.0


class ReviewApp:
    """A recording (and optionally a second one to compare) on a running viser server.

    Parameters
    ----------
    server : viser.ViserServer
        From :func:`groundstation.ui.server.start_server`.
    review : ReviewFile
        The recording (closed by the caller).
    compare : ReviewFile, optional
        A second recording overlaid on the plots.
    align : str
        ``release`` or ``start`` (see :class:`CompareAlignment`).

    """

    def __init__(
        self,
        server: viser.ViserServer,
        review: ReviewFile,
        *,
        compare: ReviewFile | None = None,
        align: str = "release",
    ) -> None:
        self.server = server
        self.review = review
        self.compare = compare
        self.alignment = (
            CompareAlignment.from_files(review, compare, align)  # type: ignore[arg-type]
            if compare is not None
            else None
        )
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.duration_s = review.duration_s
        release = first_release_s(review)
        self.t_s = release if release is not None else 0.0
        self.playing = False
        self.speed = 1.0
        self._posed_t: float | None = None
        self._plotted_t: float | None = None
        self._next_plot = 0.0
        self._slider_sync = 0.0
        self.window: WindowData | None = None
        self.ticks = 0
        # The live UI's rule: no faster than the slowest browser takes the charts.
        self.governor = RateGovernor(max_hz=PLOT_HZ, min_hz=0.5, increase_hz=1.0)
        self._lag = ClientLag(server)
        self.events: list[TimelineEvent] = timeline_events(
            review.overview, review.overview_offset_s()
        )
        summary = review.summary()
        self.clock_ratio = self._clock_ratio()

        name = getattr(review.path, "name", str(review.path))
        server.gui.set_panel_label(f"replay: {name}")
        server.gui.main_panel.dock_right()
        self.scene = RobotScene(server.scene, geometry=recorded_geometry(review.recording.robot))
        self.plots = ReviewPlots(server, truth=review.has_truth, compare=compare is not None)
        self.overview_plots = OverviewPlots(server, self.plots.overview_tab)
        self._show_overview()
        gui = server.gui
        self.status_md = gui.add_markdown("", order=0)
        self._build_timeline()
        with gui.add_folder("Session summary", order=2, expand_by_default=False):
            notes = "".join(f"\n- {n}" for n in summary.notes)
            if self.clock_ratio != 1.0:
                notes += (
                    f"\n- the station's clock ran {self.clock_ratio:.2f} s per robot second "
                    "(a simulation not in real time): playback speeds are in robot time"
                )
            gui.add_markdown("```\n" + "\n".join(summary.lines()) + "\n```" + notes)
        if compare is not None and self.alignment is not None:
            with gui.add_folder("Compare", order=3):
                cname = getattr(compare.path, "name", str(compare.path))
                text = (
                    f"**{cname}** in red, aligned by **{self.alignment.align}** "
                    f"(offset {self.alignment.offset_s:+.3f} s)"
                )
                if self.alignment.note:
                    text += f"  \n_{self.alignment.note}_"
                gui.add_markdown(text)
        self._build_whatif()
        self._build_export()
        self._wire()
        server.on_client_connect(self._on_connect)

    # -- building ----------------------------------------------------------------------------

    def _build_timeline(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Timeline", order=1):
            self.slider = gui.add_slider(
                "Time (s)", min=0.0, max=max(self.duration_s, 0.01), step=0.01,
                initial_value=min(self.t_s, self.duration_s),
            )  # fmt: skip
            self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.speed_dd = gui.add_dropdown("Speed", SPEEDS, initial_value="1x")
            self._event_labels = [
                f"{i + 1}. {e.t_s:.2f} s {e.label}"[:90] for i, e in enumerate(self.events)
            ] or [_NO_EVENTS]
            self.event_dd = gui.add_dropdown("Event", self._event_labels)
            self.jump = gui.add_button("Jump to event", icon=viser.Icon.ARROW_RIGHT)
            self.prev_ev = gui.add_button("Previous event", icon=viser.Icon.PLAYER_SKIP_BACK)
            self.next_ev = gui.add_button("Next event", icon=viser.Icon.PLAYER_SKIP_FORWARD)

    def _clock_ratio(self) -> float:
        """Station seconds per robot second over the recording (1 live; not 1 for a fast sim).

        Playback speeds are in robot time, so that 1x shows a fast-mode simulation
        (``sweep``) as the robot lived it.
        """
        first = self.review.frame_at(0.0)
        last = self.review.frame_at(self.duration_s)
        if not (first.found and last.found):
            return 1.0
        robot_s = last.values["t_mcu_s"] - first.values["t_mcu_s"]
        station_s = last.t_s - first.t_s
        if not (math.isfinite(robot_s) and robot_s > 1.0 and station_s > 0.0):
            return 1.0
        ratio = station_s / robot_s
        return 1.0 if abs(ratio - 1.0) < 0.05 else min(max(ratio, 0.01), 100.0)

    def _tuning_at(self, t_s: float) -> KalmanTuning:
        """The Kalman tuning the robot ran at ``t_s`` (last applied set before it)."""
        overview = self.review.overview
        if overview is None:
            return PAPER_KALMAN_TUNING
        offset = self.review.overview_offset_s()
        current = None
        for p in overview.params:
            if p.t_s + offset <= t_s:
                current = p
        if current is None and overview.params:
            current = overview.params[0]
        if current is None:
            return PAPER_KALMAN_TUNING
        try:
            return KalmanTuning(current.kf_q_angle, current.kf_q_bias, current.kf_r)
        except GroundstationError:
            return PAPER_KALMAN_TUNING

    def _build_whatif(self) -> None:
        gui = self.server.gui
        tuning = self._tuning_at(self.t_s)
        with gui.add_folder("Kalman what-if", order=4, expand_by_default=False):
            self.wi_from = gui.add_number("What-if from (s)", max(0.0, self.t_s - HALF_WINDOW_S))
            self.wi_to = gui.add_number(
                "What-if to (s)", min(self.duration_s, self.t_s + HALF_WINDOW_S)
            )
            self.wi_q_angle = gui.add_number("Q_angle", tuning.q_angle, step=1e-6)
            self.wi_q_bias = gui.add_number("Q_bias", tuning.q_bias, step=1e-6)
            self.wi_r = gui.add_number("R", tuning.r, step=1e-4)
            self.wi_window = gui.add_button("What-if on the plot window")
            self.wi_run = gui.add_button("Run what-if", color="green")
            self.wi_md = gui.add_markdown(
                "_the robot's own tuning at the chosen time is filled in; change it and run_"
            )
            zeros = np.zeros(2)
            self.wi_plot = gui.add_uplot(
                data=(np.array([0.0, 1.0]), zeros, zeros, zeros),
                series=(
                    {"label": "t (s)"},
                    {"label": "accel", "stroke": "#e69f00", "width": 1.0},
                    {"label": "robot KF", "stroke": "#0072b2", "width": 1.25},
                    {"label": "what-if", "stroke": "#d55e00", "width": 1.25},
                ),
                title="What-if: tilt (deg)",
                scales={"x": {"time": False, "auto": True}, "y": {"auto": True}},
                legend={"show": True, "live": False},
                height=160,
                axes=CHART_AXES,
                padding=CHART_PADDING,
            )
        self.whatif_result: Any = None

    def _build_export(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Export", order=5, expand_by_default=False):
            self.ex_from = gui.add_number("Export from (s)", max(0.0, self.t_s - HALF_WINDOW_S))
            self.ex_to = gui.add_number(
                "Export to (s)", min(self.duration_s, self.t_s + HALF_WINDOW_S)
            )
            self.ex_window = gui.add_button("Use the plot window")
            self.ex_csv = gui.add_button("Download CSV (telemetry)", icon=viser.Icon.DOWNLOAD)
            topics = ", ".join(sorted(self.review.recording.topics))
            self.ex_zip = gui.add_button("Download CSV (all topics, zip)", icon=viser.Icon.DOWNLOAD)
            self.ex_plot = gui.add_dropdown("Plot", ("tilt", "gyro", "u", "J", "what-if"))
            self.ex_png = gui.add_button("Download PNG", icon=viser.Icon.PHOTO)
            self.ex_md = gui.add_markdown(f"_topics: {topics}_")

    def _show_overview(self) -> None:
        overview = self.review.overview
        if overview is None:
            self.overview_plots.text.content = "_no overview in this file_"
            return
        t = time.perf_counter()
        series = overview_series(overview, self.review.overview_offset_s(), self.duration_s)
        self.overview_plots.show(series)
        note = " (rebuilt from the messages)" if overview.rebuilt else ""
        self.overview_plots.text.content = (
            f"Whole session, {self.duration_s:.1f} s{note}; built in "
            f"{(time.perf_counter() - t) * 1e3:.1f} ms from the overview attachment"
        )

    def _wire(self) -> None:
        @self.slider.on_update
        def _(event: viser.GuiEvent[Any]) -> None:
            if event.client is None:  # our own sync from the update thread
                return
            self.seek(self.slider.value)

        @self.play.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            with self._lock:
                if self.t_s >= self.duration_s:
                    self.t_s = 0.0
                self.playing = True

        @self.pause.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            with self._lock:
                self.playing = False

        @self.speed_dd.on_update
        def _(_: viser.GuiEvent[Any]) -> None:
            value = self.speed_dd.value
            with self._lock:
                self.speed = _speed(value) if value in SPEEDS else 1.0

        @self.jump.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            label = self.event_dd.value
            if label in self._event_labels and label != _NO_EVENTS:
                self.seek(self.events[self._event_labels.index(label)].t_s)

        @self.next_ev.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            self.step_event(+1)

        @self.prev_ev.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            self.step_event(-1)

        @self.wi_run.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            self.run_whatif()

        @self.wi_window.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            with self._lock:
                t = self.t_s
            _set(self.wi_from, max(0.0, t - HALF_WINDOW_S))
            _set(self.wi_to, min(self.duration_s, t + HALF_WINDOW_S))
            tuning = self._tuning_at(t)
            _set(self.wi_q_angle, tuning.q_angle)
            _set(self.wi_q_bias, tuning.q_bias)
            _set(self.wi_r, tuning.r)

        @self.ex_window.on_click
        def _(_: viser.GuiEvent[Any]) -> None:
            with self._lock:
                t = self.t_s
            _set(self.ex_from, max(0.0, t - HALF_WINDOW_S))
            _set(self.ex_to, min(self.duration_s, t + HALF_WINDOW_S))

        @self.ex_csv.on_click
        def _(event: viser.GuiEvent[Any]) -> None:
            self._download_csv(event.client, ["/telemetry"])

        @self.ex_zip.on_click
        def _(event: viser.GuiEvent[Any]) -> None:
            topics = [
                t for t, info in self.review.recording.topics.items()
                if info.message_encoding == "json"
            ]  # fmt: skip
            self._download_csv(event.client, topics)

        @self.ex_png.on_click
        def _(event: viser.GuiEvent[Any]) -> None:
            self._download_png(event.client)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        RobotScene.set_camera(client)

    # -- actions (also called by tests) ------------------------------------------------------

    def seek(self, t_s: object) -> float:
        """Go to ``t_s`` (clamped to the recording); returns the time taken."""
        if isinstance(t_s, bool) or not isinstance(t_s, int | float) or not math.isfinite(t_s):
            return self.t_s
        t = min(max(float(t_s), 0.0), self.duration_s)
        with self._lock:
            self.t_s = t
        return t

    def step_event(self, direction: int) -> float | None:
        """Seek to the next (+1) or previous (-1) event; None when there is none."""
        with self._lock:
            t = self.t_s
        times = [e.t_s for e in self.events]
        if direction > 0:
            later = [x for x in times if x > t + 1e-6]
            target = later[0] if later else None
        else:
            earlier = [x for x in times if x < t - 1e-6]
            target = earlier[-1] if earlier else None
        if target is None:
            return None
        return self.seek(target)

    def _range(self, lo: object, hi: object, what: str) -> tuple[float, float]:
        for v in (lo, hi):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                msg = f"{what}: the range must be two finite numbers"
                raise GroundstationError(msg)
        a = min(max(float(lo), 0.0), self.duration_s)  # type: ignore[arg-type]
        b = min(max(float(hi), 0.0), self.duration_s + 1e-3)  # type: ignore[arg-type]
        if b <= a:
            msg = f"{what}: the range {a:.2f}-{b:.2f} s is empty"
            raise GroundstationError(msg)
        return a, b

    def run_whatif(self) -> str:
        """Run the what-if with the widgets' values; returns the markdown shown."""
        try:
            a, b = self._range(self.wi_from.value, self.wi_to.value, "what-if")
            if b - a > MAX_WHATIF_S:
                b = a + MAX_WHATIF_S
            tuning = KalmanTuning(
                float(self.wi_q_angle.value), float(self.wi_q_bias.value), float(self.wi_r.value)
            )
            result = what_if(self.review, a, b, tuning)
        except (GroundstationError, TypeError, ValueError) as exc:
            text = f"**Refused:** {exc}"
            self.wi_md.content = text
            return text
        self.whatif_result = result
        x = result.t_s - result.t_s[0]
        d = minmax_envelope(
            x, (result.acc_angle_deg, result.robot_angle_deg, result.preview.angle_deg), MAX_POINTS
        )
        self.wi_plot.data = d.as_uplot()
        text = result.markdown()
        self.wi_md.content = text
        return text

    def export_csv(self, topics: list[str]) -> tuple[str, bytes]:
        """The CSV (or zip) of the export range: (file name, bytes)."""
        a, b = self._range(self.ex_from.value, self.ex_to.value, "export")
        export = range_csv(self.review, a, b, topics)
        rows = ", ".join(f"{t} {n}" for t, n in export.rows.items())
        self.ex_md.content = f"exported {a:.2f}-{b:.2f} s: {rows} rows"
        return export.name, export.data

    def _download_csv(self, client: viser.ClientHandle | None, topics: list[str]) -> None:
        try:
            name, data = self.export_csv(topics)
        except GroundstationError as exc:
            self.ex_md.content = f"**Refused:** {exc}"
            return
        if client is not None:
            client.send_file_download(name, data, save_immediately=True)

    def plot_png(self, which: str) -> tuple[str, bytes]:
        """A chart as PNG at full resolution (not decimated): (file name, bytes)."""
        stem = getattr(self.review.path, "stem", "replay")
        if which == "what-if":
            r = self.whatif_result
            if r is None:
                msg = "run a what-if first"
                raise GroundstationError(msg)
            series = [
                PlotSeries("accel", r.acc_angle_deg, "#e69f00"),
                PlotSeries("robot KF", r.robot_angle_deg, "#0072b2"),
                PlotSeries("what-if", r.preview.angle_deg, "#d55e00"),
            ]
            png = plot_png(r.t_s, series, title=f"what-if tilt (deg) {stem}", x_label="t (s)")
            return f"{stem}_whatif_{r.start_s:.1f}-{r.end_s:.1f}s.png", png
        spec = next((s for s in self.plots.specs if s.key == which), None)
        data = self.window
        if spec is None or data is None or data.x.size < 2:
            msg = f"no data for the plot {which!r} yet"
            raise GroundstationError(msg)
        series = [
            PlotSeries(label, y, COLORS[color])
            for (label, color), y in zip(spec.series, data.columns[which], strict=True)
        ]
        png = plot_png(data.x + data.t_s, series, title=f"{spec.title} {stem}", x_label="t (s)")
        return f"{stem}_{which}_{data.t_s:.2f}s.png", png

    def _download_png(self, client: viser.ClientHandle | None) -> None:
        try:
            name, data = self.plot_png(str(self.ex_plot.value))
        except GroundstationError as exc:
            self.ex_md.content = f"**Refused:** {exc}"
            return
        self.ex_md.content = f"PNG {name} ({len(data)} bytes)"
        if client is not None:
            client.send_file_download(name, data, save_immediately=True)

    # -- loop --------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the update thread."""
        self._thread = threading.Thread(target=self._run, name="review-update", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the update thread (the caller stops the server and closes the files)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        period = 1.0 / TICK_HZ
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            try:
                self._tick(now, now - last)
            except Exception:  # keep the page alive; the bug is logged
                logger.exception("review update failed")
            last = now
            self._stop.wait(max(0.0, period - (time.monotonic() - now)))

    def _tick(self, now: float, elapsed_s: float) -> None:
        with self._lock:
            if self.playing:
                step = elapsed_s * self.speed * self.clock_ratio
                self.t_s = min(self.t_s + step, self.duration_s)
                if self.t_s >= self.duration_s:
                    self.playing = False
            t = self.t_s
            playing = self.playing
        if t != self._posed_t:
            self._pose(t)
            if now >= self._slider_sync or not playing:
                self._slider_sync = now + 0.25
                _set(self.slider, round(t, 2))
        if t != self._plotted_t and now >= self._next_plot:
            self._plot(t)
            self._lag.mark(now)
            self._next_plot = now + 1.0 / self.governor.observe(now, self._lag.lag_s(now))
        self.ticks += 1

    def _pose(self, t: float) -> None:
        frame = self.review.frame_at(t)
        self._posed_t = t
        if not frame.found:
            self.status_md.content = f"**t** = {t:.3f} s: no telemetry here"
            return
        v = frame.values
        with self.server.atomic():
            self.scene.update(
                Pose(
                    phi_deg=v["kf_angle_deg"],
                    x_m=v["x_m"] if math.isfinite(v["x_m"]) else 0.0,
                    true_phi_deg=frame.truth_phi_deg,
                    true_x_m=frame.truth_x_m,
                )
            )
        nxt = next((e for e in self.events if e.t_s > t + 1e-6), None)
        upcoming = f"  \nnext: {nxt.t_s:.2f} s {nxt.label}" if nxt is not None else ""
        self.status_md.content = (
            f"**t** = {t:.3f} s of {self.duration_s:.1f} s (robot clock "
            f"{v['t_mcu_s']:.3f} s) · **{frame.mode}**  \n"
            f"tilt {v['kf_angle_deg']:+.2f} deg · u {v['u']:+.3f} · J {v['J']:.3f}{upcoming}"
        )

    def _plot(self, t: float) -> None:
        window = self.review.window(t - HALF_WINDOW_S, t + HALF_WINDOW_S)
        cmp = None
        if self.compare is not None and self.alignment is not None:
            cmp = aligned_window(
                self.compare, self.alignment, t - HALF_WINDOW_S - 0.1, t + HALF_WINDOW_S + 0.1
            )
        self._plotted_t = t
        if window.size < 2:
            return
        data = window_data(
            t, window, cmp, truth=self.review.has_truth, has_compare=self.compare is not None
        )
        self.window = data
        with self.server.atomic():
            self.plots.update(data)
