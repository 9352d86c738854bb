"""The per-client controls: tuning, Kalman, robot commands, simulation, recording.

Built with ``client.gui`` for each browser that connects (and never for a
read-only station), so a client only ever holds handles to controls it was
given: viser routes a GUI message only to the sending client's own handles
(and to shared ``server.gui`` inputs, of which the station has none).

Every callback passes the value it got to the :class:`Controller`, which
decides; widget ``min``/``max`` are only what the user sees. A refused value
snaps the widget back and the reason is shown next to it.

Callbacks return at once: the LQR preview and the Kalman preview are queued
on the controller's preview thread (``Controller.previews``, one slot per
client and preview, newest values only), which writes the result into the
page when it is done.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import viser

from groundstation.design.lqr import POSITION_HOLD_STIFF_WEIGHTS, POSITION_HOLD_WEIGHTS
from groundstation.ui import rules, typing_guard
from groundstation.ui.control_mode import (
    MODE_LABELS,
    POSITION_HOLD,
    ControlMode,
    describe,
    mode_from_label,
    mode_of,
)
from groundstation.ui.controller import Controller, GainPreview
from groundstation.ui.dispatch import mark_safety
from groundstation.ui.kalman import KalmanPreviewResult
from groundstation.ui.operators import acting_as, operator_of
from groundstation.ui.rules import Refused
from groundstation.ui.setup_tab import SetupTab
from groundstation.ui.status import RecordingState, recording_failure_text
from groundstation.ui.typing_guard import TypedRefusal
from protocol.messages import Params
from protocol.spec import Command

if TYPE_CHECKING:
    from pathlib import Path

    from groundstation.ui.setup_runner import SetupRunner

logger = logging.getLogger(__name__)

#: The position-hold presets (q_x, q_xdot, q_phi, q_phidot; R = 3) and their trade-off,
#: measured on the simulated robot (groundstation/design/README.md, "On the simulated robot").
PRESETS: dict[str, tuple[float, ...]] = {
    "gentle": POSITION_HOLD_WEIGHTS,
    "stiff": POSITION_HOLD_STIFF_WEIGHTS,
}
PRESET_R = 3.0
PRESETS_TEXT = (
    "_Presets (R = 3):_ **gentle** leans least but is too soft for the motors' friction: "
    "it rolls off metres; **stiff** holds within 3 cm, sticking and slipping there, and "
    "leans up to 9 deg after a push."
)


class RecorderControl(Protocol):
    """Start/stop recording and the last file, as the record panel needs it."""

    def start(self, directory: str | None = None) -> Path:
        """Start a new recording (into ``directory`` if given); return its path."""

    def stop(self) -> Path | None:
        """Finish the current recording; return the finished file."""

    def state(self) -> RecordingState:
        """File, size and duration of the current recording."""


class KalmanPreviewer(Protocol):
    """Runs a candidate Kalman tuning over the last seconds of raw data."""

    def __call__(
        self, q_angle: float, q_bias: float, r_measure: float, seconds: float
    ) -> KalmanPreviewResult:
        """A markdown summary and the curves (t, accel, robot's filter, candidate)."""


def format_preview(p: GainPreview) -> str:
    """K, poles and stability of a candidate, as markdown."""
    if p.reason is not None:
        return f"**Refused:** {p.reason}"
    poles = ", ".join(_pole(z) for z in p.poles)
    if p.mode == POSITION_HOLD:
        text = (
            f"**K_x** = {p.k_x:.4f}, **K_xdot** = {p.k_xdot:.4f}, "
            f"**K_phi** = {p.k1:.4f}, **K_phidot** = {p.k2:.4f}  \n"
        )
    else:
        text = f"**K1** = {p.k1:.4f}, **K2** = {p.k2:.4f}  \n"
    text += f"**poles:** {poles}  \n"
    text += "**stable**" if p.stable else "**UNSTABLE**"
    if p.settling_time_s is not None:
        text += f", settles in ~{p.settling_time_s:.2f} s"
    if p.cost_x0 is not None:
        text += f", x0'Px0 = {p.cost_x0:.3f} (5 deg)"
    return text


def _pole(z: complex) -> str:
    if abs(z.imag) < 1e-9:
        return f"{z.real:.2f}"
    return f"{z.real:.2f}{z.imag:+.2f}j"


@dataclass(slots=True)
class _Guarded:
    """A numeric widget whose value is enforced on the server."""

    handle: Any
    rng: rules.Range
    good: float
    label: str = ""
    line: Any = None  # the markdown beside it that says why a value was refused
    then: Callable[[], None] | None = None  # what a new value sets off


class ClientPanel:
    """All controls of one browser tab."""

    def __init__(
        self,
        client: viser.ClientHandle,
        controller: Controller,
        *,
        recorder: RecorderControl | None,
        kalman_preview: KalmanPreviewer | None,
        last_file: Callable[[], Path | None],
        setup: SetupRunner | None = None,
    ) -> None:
        self._client = client
        self._operator = operator_of(client)
        self._c = controller
        self._recorder = recorder
        self._kalman_preview = kalman_preview
        self._last_file = last_file
        self._shown: dict[int, str] = {}
        self._by_label: dict[str, _Guarded] = {}
        self._switched = False  # the next preview also seeds and checks the expert gains
        gui = client.gui
        applied = controller.param_state().applied or Params.defaults()
        # The switch starts at what the robot runs; it only decides the next Apply.
        self.control: ControlMode = mode_of(applied)
        self._tabs = gui.add_tab_group(order=10)
        self._build_tune(applied)
        self._build_kalman(applied)
        self._build_robot()
        self._build_record()
        self.setup_tab = SetupTab(self._tabs, client, setup) if setup is not None else None
        self._wire()
        typing_guard.attach(client, self._on_typed)
        self._show_hold_widgets(self.control == POSITION_HOLD)
        self._update_preview()
        self._update_k_preview()

    def _show_hold_widgets(self, visible: bool) -> None:
        for g in (self.q_x, self.q_xdot, self.k_x, self.k_xdot):
            g.handle.visible = visible
        for handle in (self.presets_text, self.preset):
            handle.visible = visible

    def _build_tune(self, applied: Params) -> None:
        gui = self._client.gui
        hold = self.control == POSITION_HOLD
        q_x, q_xdot = (
            (applied.q_x, applied.q_xdot)
            if hold
            else (POSITION_HOLD_WEIGHTS[0], POSITION_HOLD_WEIGHTS[1])
        )
        with self._tabs.add_tab("Tune", viser.Icon.ADJUSTMENTS):
            self.robot_mode = gui.add_markdown("")
            self.mode_switch: Any = gui.add_dropdown(
                "Control", tuple(MODE_LABELS.values()), initial_value=MODE_LABELS[self.control]
            )
            self.q_x = self._slider(rules.Q_X, q_x)
            self.q_xdot = self._slider(rules.Q_XDOT, q_xdot)
            self.presets_text = gui.add_markdown(PRESETS_TEXT)
            self.preset = gui.add_button_group("Preset", tuple(PRESETS))
            self.q11 = self._slider(rules.Q11, applied.q_phi)
            self.q22 = self._slider(rules.Q22, applied.q_phidot)
            self.r = self._slider(rules.R, applied.r)
            self.notice = gui.add_markdown("")  # the sliders' refusals, right under them
            self.preview = gui.add_markdown("")
            self.live = gui.add_checkbox("Live (10 Hz, waits for acks)", False)
            self.apply = gui.add_button("Apply", color="green", icon=viser.Icon.SEND)
            self.revert = gui.add_button("Revert", icon=viser.Icon.ARROW_BACK_UP)
            self.save = gui.add_button("Save to EEPROM", icon=viser.Icon.DEVICE_FLOPPY)
            self.save_text = gui.add_markdown("")  # Save's outcome, here rather than in Robot
            self.param_text = gui.add_markdown("")
            with gui.add_folder("Expert: K gains", expand_by_default=False):
                self.k_x = self._number(rules.K_X, applied.k_x)
                self.k_xdot = self._number(rules.K_XDOT, applied.k_xdot)
                self.k1 = self._number(rules.K1, applied.k_phi)
                self.k2 = self._number(rules.K2, applied.k_phidot)
                self.k_preview = gui.add_markdown("")
                self.apply_k = gui.add_button("Apply K", color="orange")
                self.k_notice = gui.add_markdown("")  # refusals and Apply K's outcome
        self._lines(self.notice, self.q_x, self.q_xdot, self.q11, self.q22, self.r)
        self._lines(self.k_notice, self.k_x, self.k_xdot, self.k1, self.k2)

    def _build_kalman(self, applied: Params) -> None:
        gui = self._client.gui
        with self._tabs.add_tab("Kalman", viser.Icon.WAVE_SINE):
            self.kf_q_angle = self._number(rules.KF_Q_ANGLE, applied.kf_q_angle)
            self.kf_q_bias = self._number(rules.KF_Q_BIAS, applied.kf_q_bias)
            self.kf_r = self._number(rules.KF_R, applied.kf_r)
            self.kf_window = self._number(rules.PREVIEW_S, 5.0)
            self.kf_preview_button = gui.add_button("Preview on the last seconds")
            self.kf_preview = gui.add_markdown("_press Preview_")
            empty = np.zeros(2)
            self.kf_plot = gui.add_uplot(
                data=(np.array([-5.0, 0.0]), empty, empty, empty),
                series=(
                    {"label": "t (s)"},
                    {"label": "accel", "stroke": "#e69f00", "width": 1.0},
                    {"label": "robot KF", "stroke": "#0072b2", "width": 1.25},
                    {"label": "candidate", "stroke": "#d55e00", "width": 1.25},
                ),
                title="Kalman preview (deg)",
                scales={"x": {"time": False, "auto": True}, "y": {"auto": True}},
                legend={"show": True, "live": False},
                height=160,
            )
            self.apply_kf = gui.add_button("Apply Kalman", color="green")
            self.kf_text = gui.add_markdown("")
            self.kf_notice = gui.add_markdown("")
        self._lines(self.kf_notice, self.kf_q_angle, self.kf_q_bias, self.kf_r, self.kf_window)

    def _build_robot(self) -> None:
        gui = self._client.gui
        controller = self._c
        with self._tabs.add_tab("Robot", viser.Icon.ROBOT):
            self.arm = gui.add_button("Arm", color="red", icon=viser.Icon.PLAYER_PLAY)
            # Stops the motors: its click bypasses every queue (groundstation/ui/dispatch.py).
            self.disarm = mark_safety(gui.add_button("Disarm", icon=viser.Icon.PLAYER_STOP))
            self.calibrate = gui.add_button("Calibrate", icon=viser.Icon.TARGET)
            self.reset_j = gui.add_button("Reset J", icon=viser.Icon.REFRESH)
            self.command_text = gui.add_markdown("")
            with gui.add_folder("Position hold: nudge"):
                # Moves the setpoint of a running position hold (issue 9's stretch); the
                # buttons are disabled otherwise, and the controller refuses regardless.
                self.nudge_cm = self._number(rules.NUDGE_CM, 5.0)
                self.nudge_forward = gui.add_button(
                    "Nudge forward", icon=viser.Icon.ARROW_BIG_RIGHT, disabled=True
                )
                self.nudge_back = gui.add_button(
                    "Nudge back", icon=viser.Icon.ARROW_BIG_LEFT, disabled=True
                )
                self.nudge_text = gui.add_markdown("")
                self.nudge_notice = gui.add_markdown("")  # refusals and the nudge's outcome
            self._lines(self.nudge_notice, self.nudge_cm)
            if controller.is_sim:
                with gui.add_folder("Simulation"):
                    self.push_size = self._slider(rules.PUSH_RAD_S, 1.0, label="Push (rad/s)")
                    self.push = gui.add_button("Push", icon=viser.Icon.HAND_STOP)
                    self.tilt = self._slider(rules.TILT_DEG, 5.0, label="Tilt (deg)")
                    self.set_tilt = gui.add_button("Set tilt")
                    self.sim_reset = gui.add_button("Reset simulation")
                    self.sim_text = gui.add_markdown("")
                self._lines(self.sim_text, self.push_size, self.tilt)

    def _build_record(self) -> None:
        gui = self._client.gui
        with self._tabs.add_tab("Record", viser.Icon.PLAYER_RECORD):
            folder = self._recorder.state().directory if self._recorder is not None else None
            self.rec_dir = gui.add_text("Directory", initial_value=folder or "")
            self.rec_start = gui.add_button("Start recording", color="red")
            self.rec_stop = gui.add_button("Stop recording")
            self.download = gui.add_button("Download last file", icon=viser.Icon.DOWNLOAD)
            self.rec_text = gui.add_markdown("")  # the last action's outcome
            self.rec_state = gui.add_markdown("")  # what the recorder does now

    # -- widgets ----------------------------------------------------------------------

    def _slider(self, rng: rules.Range, value: float, *, label: str | None = None) -> _Guarded:
        v = rng.clamp(value)
        text = label or rng.label
        h = self._client.gui.add_slider(
            text, min=rng.lo, max=rng.hi, step=rng.step, initial_value=v
        )
        return self._keep(_Guarded(h, rng, v, text))

    def _number(self, rng: rules.Range, value: float) -> _Guarded:
        v = rng.clamp(value)
        h = self._client.gui.add_number(rng.label, v, min=rng.lo, max=rng.hi, step=rng.step)
        return self._keep(_Guarded(h, rng, v, rng.label))

    def _keep(self, g: _Guarded) -> _Guarded:
        self._by_label[g.label] = g
        return g

    def _on_typed(self, refusal: TypedRefusal) -> None:
        """A key the page refused in a number box: back to where typing began, and why."""
        g = self._by_label.get(refusal.label)
        if g is None:  # not one of this panel's boxes (a hand-made report)
            logger.info("typing refusal for unknown box %r", refusal.label)
            return
        before = g.good
        if refusal.start is not None:
            with contextlib.suppress(Refused):  # a start the server refuses: keep the last good
                g.good = g.rng.check(refusal.start)
        g.handle.value = g.good
        line = g.line if g.line is not None else self.notice
        self._show(line, f"**Refused:** {refusal.reason()}; kept {g.good:g}")
        if g.good != before and g.then is not None:
            self._act(g.then)

    @staticmethod
    def _lines(line: Any, *guarded: _Guarded) -> None:
        """Say the refusals of these widgets in ``line`` (in their tab, near them)."""
        for g in guarded:
            g.line = line

    def _on_value(self, g: _Guarded, then: Callable[[], None]) -> None:
        g.then = then

        def callback(event: viser.GuiEvent[Any]) -> None:
            if event.client is None:  # our own write-back: no feedback loop
                return
            line = g.line if g.line is not None else self.notice
            try:
                g.good = g.rng.check(g.handle.value)
            except Refused as exc:
                bad = g.handle.value
                g.handle.value = g.good  # snap back; the reason stays visible
                self._show(line, f"**Refused:** {exc} (kept {g.good:g})")
                logger.info("refused %r for %s from client %s", bad, g.rng.label, event.client_id)
                return
            self._show(line, "")
            self._act(then)

        g.handle.on_update(callback)

    def _act(self, action: Callable[[], object]) -> None:
        """Run a control's action as this page's client (the log names who did it)."""
        with acting_as(self._operator):
            _guarded(action)

    def _button(self, handle: Any, action: Callable[[], object]) -> None:
        handle.on_click(lambda event: self._act(action))

    def _wire(self) -> None:
        c = self._c
        for g in (self.q11, self.q22, self.r):
            self._on_value(g, self._design_changed)
        for g in (self.q_x, self.q_xdot):
            self._on_value(g, self._design_changed)
        for g in (self.k_x, self.k_xdot, self.k1, self.k2):
            self._on_value(g, self._update_k_preview)
        self.mode_switch.on_update(self._on_mode_switch)
        for g in (self.kf_q_angle, self.kf_q_bias, self.kf_r, self.kf_window):
            self._on_value(g, lambda: None)
        self.live.on_update(self._on_live)
        self._button(self.apply, self._apply)
        self._button(self.preset, lambda: self._preset(self.preset.value))
        self._button(self.revert, self._revert)
        self._button(self.save, lambda: self._show(self.save_text, c.command(Command.SAVE_PARAMS)))
        self._button(self.apply_k, self._apply_k)
        self._button(self.apply_kf, self._apply_kf)
        self._button(self.kf_preview_button, self._run_kalman_preview)
        self._button(self.arm, lambda: c.command(Command.ARM))
        self._button(self.disarm, lambda: c.command(Command.DISARM))
        self._button(self.calibrate, lambda: c.command(Command.CALIBRATE))
        self._button(self.reset_j, lambda: c.command(Command.RESET_J))
        self._on_value(self.nudge_cm, lambda: None)
        self._button(self.nudge_forward, lambda: self._nudge(1))
        self._button(self.nudge_back, lambda: self._nudge(-1))
        if c.is_sim:
            # The sizes are checked here like every value (they were never wired: a
            # push was always the initial 1 rad/s, whatever the page showed).
            for g in (self.push_size, self.tilt):
                self._on_value(g, lambda: None)
            # Each outcome also in the folder, beside the button (the command line is above).
            self._button(
                self.push, lambda: self._show(self.sim_text, c.sim_push(self.push_size.good))
            )
            self._button(
                self.set_tilt, lambda: self._show(self.sim_text, c.sim_tilt(self.tilt.good))
            )
            self._button(self.sim_reset, lambda: self._show(self.sim_text, c.sim_reset()))
        self._button(self.rec_start, self._rec_start)
        self._button(self.rec_stop, self._rec_stop)
        self._button(self.download, self._download)

    # -- actions ----------------------------------------------------------------------

    def _lqr_values(self) -> tuple[float, float, float]:
        return (self.q11.good, self.q22.good, self.r.good)

    def _hold_values(self) -> tuple[float, float, float, float, float]:
        return (self.q_x.good, self.q_xdot.good, *self._lqr_values())

    def _on_mode_switch(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is None:  # our own write-back
            return
        try:
            mode = mode_from_label(self.mode_switch.value)
        except Refused as exc:
            self.mode_switch.value = MODE_LABELS[self.control]  # snap back
            self.notice.content = f"**Refused:** {exc}"
            logger.info("refused control mode %r from client %s", exc, event.client_id)
            return
        self.notice.content = ""
        self._act(lambda: self.set_control(mode))

    def _on_live(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is not None:  # not our own write-back
            self._act(lambda: self._c.set_live(self.live.value))

    def set_control(self, mode: ControlMode) -> None:
        """Show the widgets of ``mode``; the next Apply sends its design.

        The preview thread designs it, then (in that order) seeds the expert
        K_x, K_xdot from the design and checks the expert gains.
        """
        self.control = mode
        self._show_hold_widgets(mode == POSITION_HOLD)
        self._switched = True
        self._design_changed()

    @staticmethod
    def _write(values: Iterable[tuple[_Guarded, float]]) -> None:
        """Show these values in their widgets (clamped to range; the callbacks ignore it)."""
        for g, value in values:
            g.good = g.rng.clamp(value)
            g.handle.value = g.good

    def _preset(self, name: object) -> None:
        """Set the design's sliders to a preset; Apply (or Live) sends it, as for a slider."""
        weights = PRESETS.get(name) if isinstance(name, str) else None
        if weights is None:  # a raw client can send anything
            self.notice.content = f"**Refused:** preset {name!r} is not one of {', '.join(PRESETS)}"
            return
        if self.control != POSITION_HOLD:
            self.notice.content = "**Refused:** the presets are for position hold"
            return
        widgets = (self.q_x, self.q_xdot, self.q11, self.q22, self.r)
        self._write(zip(widgets, (*weights, PRESET_R), strict=True))
        self.notice.content = ""
        self._design_changed()

    def _nudge(self, direction: int) -> None:
        self._show(self.nudge_notice, self._c.nudge(self.nudge_cm.good, direction))

    def _apply_kf(self) -> None:
        self._show(self.kf_notice, "")  # the outcome goes to the line above
        self._set_kf_text(
            self._c.apply_kalman(self.kf_q_angle.good, self.kf_q_bias.good, self.kf_r.good)
        )

    def _apply(self) -> None:
        self._show(self.notice, "")  # an old refusal is not about this Apply
        if self.control == POSITION_HOLD:
            self._c.apply_lqr4(*self._hold_values())
        else:
            self._c.apply_lqr(*self._lqr_values())

    def _apply_k(self) -> None:
        # The outcome beside the Apply K button, where the expert's eyes are.
        if self.control == POSITION_HOLD:
            text = self._c.apply_k4(
                self.k_x.good,
                self.k_xdot.good,
                self.k1.good,
                self.k2.good,
                q_x=self.q_x.good,
                q_xdot=self.q_xdot.good,
            )
        else:
            text = self._c.apply_k(self.k1.good, self.k2.good)
        self._show(self.k_notice, text)

    def _design_changed(self) -> None:
        self._update_preview()
        if self.control == POSITION_HOLD:
            self._c.live_lqr4(*self._hold_values())
        else:
            self._c.live_lqr(*self._lqr_values())

    def _update_preview(self) -> None:
        """Queue the design preview; it reads the sliders when it runs (newest values)."""
        self._c.previews.submit((self._client.client_id, "design"), self._run_preview)

    def _run_preview(self) -> None:
        """On the preview thread: design, show; after a mode switch also the expert gains."""
        hold = self.control == POSITION_HOLD
        if hold:
            p = self._c.preview_lqr4(*self._hold_values())
        else:
            p = self._c.preview_lqr(*self._lqr_values())
        self.preview.content = format_preview(p)
        if not self._switched:
            return
        self._switched = False
        if hold and p.reason is None and self.k_x.good == 0.0 and self.k_xdot.good == 0.0:
            # Expert entry starts from the design, not from a K_x = 0 that cannot hold x.
            self._write(((self.k_x, p.k_x), (self.k_xdot, p.k_xdot)))
        self._update_k_preview()

    def _update_k_preview(self) -> None:
        if self.control == POSITION_HOLD:
            p = self._c.preview_k4(self.k_x.good, self.k_xdot.good, self.k1.good, self.k2.good)
        else:
            p = self._c.preview_k(self.k1.good, self.k2.good)
        self.k_preview.content = format_preview(p)

    def _revert(self) -> None:
        self._show(self.notice, "")
        self._c.revert()
        sent = self._c.param_state().pending
        if sent is None:
            return
        # The widgets show what is being reverted to (their callbacks ignore our writes).
        mode = mode_of(sent)
        self.mode_switch.value = MODE_LABELS[mode]
        self._write(
            (
                (self.k_x, sent.k_x),
                (self.k_xdot, sent.k_xdot),
                (self.q11, sent.q_phi),
                (self.q22, sent.q_phidot),
                (self.r, sent.r),
                (self.k1, sent.k_phi),
                (self.k2, sent.k_phidot),
                (self.kf_q_angle, sent.kf_q_angle),
                (self.kf_q_bias, sent.kf_q_bias),
                (self.kf_r, sent.kf_r),
            )
        )
        if mode == POSITION_HOLD:
            self._write(((self.q_x, sent.q_x), (self.q_xdot, sent.q_xdot)))
        self.control = mode
        self._show_hold_widgets(mode == POSITION_HOLD)
        self._update_preview()
        self._update_k_preview()

    def _set_kf_text(self, text: str) -> None:
        self.kf_text.content = text

    def _run_kalman_preview(self) -> None:
        if self._kalman_preview is None:
            self.kf_preview.content = "_Kalman preview is not available_"
            return
        self.kf_preview.content = "_running..._"
        run = self._kalman_preview
        values = (self.kf_q_angle.good, self.kf_q_bias.good, self.kf_r.good, self.kf_window.good)

        def job() -> None:  # filterpy over seconds of data: on the preview thread
            result = run(*values)
            self.kf_preview.content = result.text
            if result.curves is not None:
                self.kf_plot.data = result.curves

        self._c.previews.submit((self._client.client_id, "kalman"), job)

    def _rec_start(self) -> None:
        if self._recorder is None:
            self.rec_text.content = "**Refused:** recording is not available"
            return
        try:
            path = self._recorder.start(self.rec_dir.value)
        except Exception as exc:
            self.rec_text.content = f"**Recording failed:** {exc}"
            return
        self.rec_text.content = f"recording to `{path}`"

    def _rec_stop(self) -> None:
        if self._recorder is None:
            return
        path = self._recorder.stop()
        self.rec_text.content = f"finished `{path}`" if path else "not recording"

    def _download(self) -> None:
        path = self._last_file()
        if path is None:
            self.rec_text.content = "**Refused:** no finished recording yet"
            return
        try:
            data = path.read_bytes()
        except OSError as exc:
            self.rec_text.content = f"**Cannot read** `{path}`: {exc.strerror}"
            return
        self._client.send_file_download(path.name, data, save_immediately=True)
        self.rec_text.content = f"sent `{path.name}` ({len(data) / 1e6:.2f} MB)"

    # -- refresh (UI loop) -----------------------------------------------------------

    def _show(self, handle: Any, text: str) -> None:
        key = id(handle)
        if self._shown.get(key) != text:
            self._shown[key] = text
            handle.content = text

    def refresh(self) -> None:
        """Show the controller's shared state (call inside ``server.atomic()``)."""
        st = self._c.param_state()
        badge = {"idle": "", "pending": "**PENDING** ", "applied": "**APPLIED** "}.get(
            st.outcome, "**REJECTED** "
        )
        text = badge + st.text
        if st.applied is not None:
            a = st.applied
            pos = f"Q_x = {a.q_x:g}, Q_xdot = {a.q_xdot:g}, " if mode_of(a) == POSITION_HOLD else ""
            text += (
                f"  \n_robot now:_ K1 = {a.k_phi:.4f}, K2 = {a.k_phidot:.4f}, {pos}"
                f"Q11 = {a.q_phi:g}, Q22 = {a.q_phidot:g}, R = {a.r:g}"
            )
        self._show(self.param_text, text)
        self._show(self.robot_mode, robot_mode_text(st.applied, self._c.encoder_fallback))
        self._show(self.kf_text, text if st.outcome != "idle" else "")
        command_text = self._c.command_text
        self._show(self.command_text, command_text)
        # The ack also lands beside the button that sent it.
        last = self._c.last_command
        if last == Command.SAVE_PARAMS:
            self._show(self.save_text, command_text)
        elif last == Command.NUDGE:
            self._show(self.nudge_notice, command_text)
        self._refresh_nudge()
        if self._recorder is not None:
            rs = self._recorder.state()
            if rs.path is not None:
                rec = f"recording `{rs.path}`: {rs.size_bytes / 1e6:.2f} MB, {rs.duration_s:.0f} s"
            elif rs.failure:
                rec = recording_failure_text(rs)
            else:
                rec = f"not recording; last file `{rs.last_file}`" if rs.last_file else ""
            # Its own line: the refresh must not overwrite an action's outcome.
            if rec:
                self._show(self.rec_state, rec)

    def _refresh_nudge(self) -> None:
        refusal = self._c.nudge_refusal()
        disabled = refusal is not None
        for button in (self.nudge_forward, self.nudge_back):
            if button.disabled != disabled:
                button.disabled = disabled
        self._show(self.nudge_text, nudge_text(refusal, self._c.setpoint_m()))


def _guarded(action: Callable[[], object]) -> None:
    """Run a control's action; a bug is one log line, not a traceback in viser's pool."""
    try:
        action()
    except Exception as exc:
        logger.error("UI action failed: %s: %s", type(exc).__name__, exc)
        logger.debug("UI action failed", exc_info=True)


def nudge_text(refusal: str | None, setpoint_m: float | None) -> str:
    """The nudge folder's line: why it is off, or the setpoint the robot holds."""
    if refusal is not None:
        return f"_{refusal}_"
    if setpoint_m is None:
        return "position hold runs"
    return f"holding x = {setpoint_m:+.3f} m (the position plot's dashed line)"


def robot_mode_text(applied: Params | None, encoder_fallback: int = 0) -> str:
    """The panel's line of what the robot runs (from the echoed parameters, not the switch)."""
    return f"Robot runs: {describe(applied, encoder_fallback)}"


def finite_or(value: float, default: float) -> float:
    """``value`` when finite, else ``default``."""
    return value if math.isfinite(value) else default
