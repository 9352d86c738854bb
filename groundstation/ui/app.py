"""The live page: shared view (3D, plots, status) plus per-client controls.

One thread, :meth:`LiveApp._run`, sends everything the browsers see, in
``server.atomic()`` batches at a fixed tick (30 Hz for the 3D pose, plots at
the rate the slowest browser keeps up with, as the pages report it
(:mod:`groundstation.ui.client_health`), text at 4 Hz), never per
telemetry frame. A change of the robot's mode or fault is the exception: the
status line goes out in the first tick that sees it, ahead of that tick's
plots, and every page shows it as soon as it arrives
(:mod:`groundstation.ui.urgent`), so a Disarm is seen at once.

Controls are built per client in ``on_client_connect``; a read-only station
builds none, so its clients hold no handle that could change anything.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from groundstation.listener import EventLevel
from groundstation.robot.geometry import RobotGeometry
from groundstation.ui.client_health import ClientHealth
from groundstation.ui.control_mode import POSITION_HOLD, mode_of
from groundstation.ui.controller import Controller, Designer
from groundstation.ui.live_model import LiveModel, LiveStatus
from groundstation.ui.panels import ClientPanel, KalmanPreviewer, RecorderControl
from groundstation.ui.plots import WINDOW_S, ClientLag, LivePlots
from groundstation.ui.rate import RateGovernor
from groundstation.ui.robot3d import Pose, RobotScene
from groundstation.ui.runaway_watch import RunawayReading, RunawayWatch, wheel_speed_limit_mps
from groundstation.ui.setup_runner import SetupRunner
from groundstation.ui.sim_supervisor import SimNotice
from groundstation.ui.status import RecordingState, format_log, format_status, loop_period_us
from groundstation.ui.urgent import show_at_once

logger = logging.getLogger(__name__)

TICK_HZ = 30.0
SCENE_HZ = 15.0  # each pose update costs every browser a WebGL frame
TEXT_HZ = 4.0


@dataclass(frozen=True, slots=True)
class AppOptions:
    """How the page behaves."""

    read_only: bool = False
    sim: bool = False
    title: str = "groundstation"
    geometry: RobotGeometry | None = None  # the robot file's shape (None: the paper's robot)


class LiveApp:
    """The live dashboard on a running viser server.

    Parameters
    ----------
    server : viser.ViserServer
        From :func:`groundstation.ui.server.start_server`.
    model : LiveModel
        Registered as a listener of the session by the caller.
    controller : Controller or None
        The control rules; None (or ``options.read_only``) serves no control.
    designer : Designer, optional
        For the optimal-cost reference beside J.
    emit : callable, optional
        ``Session.emit(level, source, code, text)``: the runaway warning's line goes
        into the session's log (the page's Log and the recording); without it, into
        the page's Log only.

    """

    def __init__(
        self,
        server: viser.ViserServer,
        model: LiveModel,
        controller: Controller | None,
        *,
        options: AppOptions = AppOptions(),
        designer: Designer | None = None,
        recorder: RecorderControl | None = None,
        kalman_preview: KalmanPreviewer | None = None,
        last_file: Callable[[], Path | None] = lambda: None,
        sim_notice: Callable[[], SimNotice | None] | None = None,
        emit: Callable[[EventLevel, str, str, str], None] | None = None,
        setup: SetupRunner | None = None,
    ) -> None:
        self.server = server
        self._setup = setup
        self.model = model
        self.controller = None if options.read_only else controller
        self.options = options
        self._designer = designer
        self._recorder = recorder
        self._kalman_preview = kalman_preview
        self._last_file = last_file
        self._sim_notice = sim_notice
        self._emit = emit
        self.runaway = RunawayWatch()
        self._reading: RunawayReading | None = None
        self._panels: dict[int, ClientPanel] = {}
        self._panels_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.governor = RateGovernor(max_hz=25.0, min_hz=2.0)
        self._lag = ClientLag(server)
        # Only a client that may control reports its lag (it slows everyone's plots).
        self.health = ClientHealth(enabled=self.controller is not None)
        self._p_cache: tuple[tuple[float, ...], np.ndarray | None] | None = None
        self._shown_mode: tuple[int, int] | None = None  # (mode, fault) the status line says
        self.ticks = 0

        server.gui.set_panel_label(options.title)
        # Docked, so the 3D canvas lies between the plots and the controls.
        server.gui.main_panel.dock_right()
        self.scene = RobotScene(server.scene, geometry=options.geometry)
        self.plots = LivePlots(server, sim=options.sim)
        self.status_md = server.gui.add_markdown("**Mode:** starting", order=0)
        # The simulator's supervisor: a restart is said here, under the status, for a while.
        self.sim_md = server.gui.add_markdown("", order=0.5, visible=False)
        if self.controller is None:
            server.gui.add_markdown("_Read-only view: this station serves no controls._", order=1)
        with server.gui.add_folder("Log", order=100, expand_by_default=False):
            self.log_md = server.gui.add_markdown("_no events yet_")
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    # -- clients ---------------------------------------------------------------------

    def _on_connect(self, client: viser.ClientHandle) -> None:
        RobotScene.set_camera(client)
        show_at_once(client, (self.status_md,))
        self.health.attach(client)
        if self.controller is None:
            return
        panel = ClientPanel(
            client,
            self.controller,
            recorder=self._recorder,
            kalman_preview=self._kalman_preview,
            last_file=self._last_file,
            setup=self._setup,
        )
        with self._panels_lock:
            self._panels[client.client_id] = panel
        logger.info("client %d connected (controls built)", client.client_id)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        self.health.forget(client.client_id)
        with self._panels_lock:
            panel = self._panels.pop(client.client_id, None)
        if panel is not None and panel.setup_tab is not None:
            panel.setup_tab.close()  # a step this page ran stops
        if self.controller is not None:  # its previews would write into a gone page
            self.controller.previews.discard(client.client_id)

    def panel(self, client_id: int) -> ClientPanel | None:
        """The controls of one client (tests)."""
        with self._panels_lock:
            return self._panels.get(client_id)

    # -- loop --------------------------------------------------------------------------

    def start(self) -> None:
        """Start the update thread."""
        self._thread = threading.Thread(target=self._run, name="ui-update", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the update thread and the previews (the caller stops the server)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self.controller is not None:
            self.controller.close()

    def _run(self) -> None:
        period = 1.0 / TICK_HZ
        next_t = time.monotonic()
        next_plot = next_t
        next_scene = next_t
        next_text = next_t
        while not self._stop.is_set():
            now = time.monotonic()
            try:
                self._tick(
                    now, plots=now >= next_plot, scene=now >= next_scene, text=now >= next_text
                )
            except Exception:  # keep the page alive; the bug is logged
                logger.exception("UI update failed")
            if now >= next_plot:
                lag_s = max(self._lag.lag_s(now), self.health.lag_s(now))
                rate = self.governor.observe(now, lag_s)
                next_plot = now + 1.0 / rate
            if now >= next_scene:
                # The 3D view follows the plots' rate when a browser falls behind.
                next_scene = now + max(1.0 / SCENE_HZ, 1.0 / self.governor.rate_hz)
                if self.ticks % 60 == 0:
                    logger.debug("plots at %.1f Hz (client lag %.2f s)", rate, lag_s)
            if now >= next_text:
                next_text = now + 1.0 / TEXT_HZ
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind (a slow tick): do not try to catch up
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(max(0.0, delay))

    def _tick(self, now: float, *, plots: bool, scene: bool, text: bool) -> None:
        if self.controller is not None:
            self.controller.tick()
        st = self.model.status()
        tm = st.telemetry
        self._reading = self._watch(st, now)
        mode = (tm.mode, tm.fault) if tm is not None else None
        mode_changed = mode != self._shown_mode
        if mode_changed:
            # Alone and first: nothing of this tick is queued ahead of it.
            self._shown_mode = mode
            self.status_md.content = self._status_text(st)
            self.server.flush()
            text = True  # the log and the panels follow in the batch
        with self.server.atomic():
            if tm is not None and scene:
                truth = st.truth if self.options.sim else None
                self.scene.update(
                    Pose(
                        phi_deg=tm.kf_angle_deg,
                        x_m=st.x_m,
                        true_phi_deg=truth.phi_deg if truth else None,
                        true_x_m=truth.x_m if truth else None,
                    )
                )
            if plots:
                setpoint = self.controller.setpoint_m() if self.controller is not None else None
                self.plots.update(self.model.window(WINDOW_S), self._j_opt(st), setpoint)
            if text:
                if not mode_changed:
                    self.status_md.content = self._status_text(st)
                self.log_md.content = format_log(st)
                self._show_sim_notice()
                with self._panels_lock:
                    panels = list(self._panels.values())
                for p in panels:
                    p.refresh()
        self._lag.mark(now)
        self.ticks += 1

    def _status_text(self, st: LiveStatus) -> str:
        rec = self._recorder.state() if self._recorder is not None else RecordingState()
        return format_status(
            st, rec, now_s=self.model.now_s(), sim=self.options.sim, watch=self._reading
        )

    def _watch(self, st: LiveStatus, now: float) -> RunawayReading | None:
        """One sample of the runaway watch per tick; a number turning red is said once."""
        tm = st.telemetry
        if tm is None:
            return None
        reading = self.runaway.observe(
            now,
            loop_us=tm.loop_us,
            period_us=loop_period_us(st),
            speed_mps=st.x_dot_mps,
            speed_limit_mps=wheel_speed_limit_mps(st.applied),
        )
        for line in reading.lines:
            logger.warning("%s", line)
            if self._emit is not None:  # the session's log: the page's Log and the recording
                self._emit("warning", "ui", "runaway_warning", line)
            else:
                self.model.note("warning", line)
        return reading

    def _show_sim_notice(self) -> None:
        notice = self._sim_notice() if self._sim_notice is not None else None
        text = sim_notice_text(notice, time.time())
        if text != self.sim_md.content:
            self.sim_md.content = text
            self.sim_md.visible = bool(text)

    def _j_opt(self, st: object) -> float | None:
        """x0'Px0 for the state at the last ARM, with P of the applied weights."""
        arm = getattr(st, "arm_state", None)
        applied = getattr(st, "applied", None)
        if arm is None or self._designer is None:
            return None
        key = (
            (applied.q_phi, applied.q_phidot, applied.r)
            if applied is not None
            else (1650.0, 25.0, 3.0)
        )
        # Position hold (issue 9): P of the 4-state design, x0 = (0, 0, phi, phi_dot)
        # (x counts from where the robot was armed).
        weights: tuple[float, ...] = key
        if applied is not None and mode_of(applied) == POSITION_HOLD:
            weights = (applied.q_x, applied.q_xdot, *key)
        hold = len(weights) == 5
        if self._p_cache is None or self._p_cache[0] != weights:
            pv = self._designer.lqr4(*weights) if hold else self._designer.lqr(*key)
            p = np.array(pv.p_matrix) if pv.p_matrix is not None else None
            self._p_cache = (weights, p)
        p_matrix = self._p_cache[1]
        if p_matrix is None:
            return None
        x0 = np.array((0.0, 0.0, *arm) if hold else arm)
        return float(x0 @ p_matrix @ x0)


#: How long the page keeps saying that the simulator was restarted.
SIM_NOTICE_S = 60.0


def sim_notice_text(notice: SimNotice | None, now_s: float) -> str:
    """The simulator's line under the status ('' when there is nothing to say).

    A stop or a failed restart stays until the simulator is back; the restart
    itself is shown for ``SIM_NOTICE_S``.
    """
    if notice is None:
        return ""
    if notice.level == "info" and now_s - notice.t_s > SIM_NOTICE_S:
        return ""
    clock = time.strftime("%H:%M:%S", time.localtime(notice.t_s))
    badge = "**Simulator:**" if notice.level == "info" else "**Simulator DOWN:**"
    return f"{badge} {notice.text} ({clock})"
