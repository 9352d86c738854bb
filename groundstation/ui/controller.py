"""What the browser's controls do, decided on the server (no viser here).

Every control in the page calls one method of :class:`Controller`, from
viser's thread pool; the session calls :meth:`Controller.on_received` from
its thread; the UI loop calls :meth:`Controller.tick`. One lock guards the
state, and nothing is sent to the robot without passing ``rules`` and the
design checks: a refused value never leaves the station, and the reason is
kept for the page to show. Every value from a page goes through
``rules.number`` (a ``str`` or ``bool`` is refused, never converted), and a
refusal is one line, never a traceback.

The LQR designs behind the previews and the live candidates run on one
:class:`~groundstation.ui.preview_worker.PreviewWorker` thread
(:attr:`Controller.previews`), newest request first-come, so that a slider
drag never waits in front of a command.

Parameter cycle: Apply sends the whole PARAMS set (the applied one with the
edited fields replaced: every gain and weight of the chosen control mode, so
a 2-state Apply also zeroes k_x, k_xdot, q_x, q_xdot) -> *pending* until the
PARAM_ACK with the same request id -> *applied* (the values the robot echoed) or *rejected* (the
robot's status and field, or the station's design reason). Live mode sends
the newest candidate at most every ``live_period_s`` and never while a set
is still pending, so pushes wait for acks.

Every operator action (a command, a nudge, a simulated push, tilt or reset,
an apply, a live push, a revert), sent or refused, is one line in the
session's event log (``ui.<action>``, and so in the recording's ``/log``)
naming the operator who took it (``groundstation.ui.operators``). A refused
action is ``ui.refused``: only an action that happened carries its own name
(a ``ui.push`` line is a push the recording's summary counts).
"""

from __future__ import annotations

import logging
import math
import queue
import struct
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import msgspec

from groundstation.errors import DesignError
from groundstation.params_file import ParamsFileError, params_from_toml
from groundstation.record.summary import OPERATOR_SOURCE
from groundstation.ui import rules
from groundstation.ui.control_mode import MODE_LABELS, PAPER, POSITION_HOLD, ControlMode, mode_of
from groundstation.ui.operators import Operator, action_line, current_operator
from groundstation.ui.preview_worker import PreviewWorker
from groundstation.ui.rules import Refused
from protocol.messages import CommandAck, Event, ParamAck, Params, Telemetry
from protocol.spec import PARAM_FIELDS, Command, EventCode, Mode, ParamStatus

if TYPE_CHECKING:
    from groundstation.session_types import CommandResult, ParamResult

logger = logging.getLogger(__name__)


class StationLink(Protocol):
    """What the controller needs from the session (``groundstation.session.Session`` has it)."""

    def submit_params(self, params: Params) -> Future[ParamResult]:
        """Check and send PARAM_SET; the future resolves on the ack (raises DesignError)."""

    def submit_command(self, command: Command, *, arg: float = 0.0) -> Future[CommandResult]:
        """Send COMMAND (``arg``: NUDGE's metres); the future resolves on the ack or a timeout."""


class SimControls(Protocol):
    """The simulated robot's disturbances (simulation only)."""

    def push(self, impulse_rad_s: float) -> object:
        """Add ``impulse_rad_s`` to phi_dot at once."""

    def reset(self) -> object:
        """Put the robot back at the set tilt, x = 0."""

    def set_tilt(self, tilt_deg: float) -> object:
        """Place the body at ``tilt_deg``."""


@dataclass(frozen=True, slots=True)
class GainPreview:
    """A candidate gain set as the design checks see it, before anything is sent.

    ``k1``/``k2`` are K_phi/K_phidot; a position-hold preview (``mode``) also
    carries K_x, K_xdot and its weights q_x, q_xdot (all 0 in the paper's mode).
    """

    q11: float | None
    q22: float | None
    r: float | None
    k1: float | None
    k2: float | None
    poles: tuple[complex, ...]
    stable: bool
    settling_time_s: float | None
    cost_x0: float | None
    p_matrix: tuple[tuple[float, ...], ...] | None
    reason: str | None  # why it cannot be sent, None when it can
    k_x: float = 0.0
    k_xdot: float = 0.0
    q_x: float = 0.0
    q_xdot: float = 0.0
    mode: ControlMode = PAPER


class Designer(Protocol):
    """The design part as the controller uses it."""

    def lqr(self, q11: float, q22: float, r: float) -> GainPreview:
        """Design K for (Q11, Q22, R) and check it."""

    def check_k(self, k1: float, k2: float) -> GainPreview:
        """Check expert gains."""

    def lqr4(self, q_x: float, q_xdot: float, q11: float, q22: float, r: float) -> GainPreview:
        """Design the 4-state K (position hold) for ``diag(q_x, q_xdot, Q11, Q22)``, R."""

    def check_k4(self, k_x: float, k_xdot: float, k1: float, k2: float) -> GainPreview:
        """Check expert position-hold gains on the 4-state model."""


ParamOutcome = Literal["idle", "pending", "applied", "rejected"]


@dataclass(frozen=True, slots=True)
class ParamState:
    """The parameter cycle as the page shows it."""

    outcome: ParamOutcome
    text: str
    applied: Params | None
    pending: Params | None
    history_depth: int


@dataclass(slots=True)
class _Pending:
    params: Params
    what: str
    future: Future[ParamResult]
    remember: bool = True  # False for a revert: the replaced set is not a revert target
    note: str = ""  # a control-mode switch, kept in the outcome line


def _field_name(index: int) -> str:
    return PARAM_FIELDS[index].name if 0 <= index < len(PARAM_FIELDS) else "-"


class Controller:
    """Server-side state and rules behind every control of the page.

    Parameters
    ----------
    link : StationLink
        Where parameter sets and commands go (the session).
    designer : Designer
        LQR design and gain checks.
    sim : SimControls, optional
        The simulated robot's disturbances; None on a real robot.
    clock : callable
        Monotonic seconds (tests pass a fake).
    live_period_s : float
        Shortest time between two live pushes (0.1 s: 10 Hz).

    Notes
    -----
    Locking: the session resolves futures and calls listeners from its own
    thread, possibly while holding its lock, and this class calls the session
    while holding its own. To keep the lock order one-way, nothing that runs
    on the session's thread takes this class's lock: results and acks go
    into a queue that the next action or :meth:`tick` drains.

    """

    def __init__(
        self,
        link: StationLink,
        designer: Designer,
        *,
        sim: SimControls | None = None,
        clock: Callable[[], float] = time.monotonic,
        live_period_s: float = 0.1,
    ) -> None:
        self._link = link
        self._designer = designer
        self._sim = sim
        self._clock = clock
        self._lock = threading.RLock()
        self._inbox: queue.SimpleQueue[tuple[str, object]] = queue.SimpleQueue()
        self._mode: int | None = None
        self._encoder_fallback = 0  # dead wheels of an ENCODER_FALLBACK while ARMED
        self._applied: Params | None = None
        self._history: list[Params] = []
        self._pending: _Pending | None = None
        self._outcome: ParamOutcome = "idle"
        self._text = "no parameters from the robot yet"
        self._command_text = ""
        self._last_command: Command | None = None  # what the command line is about (None: sim)
        self._nudge_cm = 0.0  # the last NUDGE sent, for its outcome line
        self._live = False
        self._live_period_s = live_period_s
        self._live_candidate: tuple[str, Params, Operator | None] | None = None
        self._live_generation = 0  # a live design started before the last switch is stale
        self._last_live_send_s = -1e9
        self.previews = PreviewWorker()
        self.revision = 0  # bumped on every visible change

    def close(self) -> None:
        """Stop the preview thread (what waits is dropped)."""
        self.previews.close()

    @property
    def is_sim(self) -> bool:
        """True when the simulated robot's disturbances are available."""
        return self._sim is not None

    # -- session thread: never takes the lock ------------------------------------------

    def on_received(self, t_ns: int, received: object) -> None:
        """Acks and the mode, from the session (``received`` has ``.message``)."""
        msg = getattr(received, "message", None)
        if isinstance(msg, Telemetry):
            self._mode = msg.mode  # one attribute store: atomic
            if msg.mode != Mode.ARMED:  # the firmware's fallback lasts until ARMED is left
                self._encoder_fallback = 0
        elif isinstance(msg, Event) and msg.code == EventCode.ENCODER_FALLBACK:
            self._encoder_fallback = msg.arg or 3
        elif isinstance(msg, ParamAck):
            self._inbox.put(("param_ack", msg))
        elif isinstance(msg, CommandAck):
            self._mode = msg.mode

    def on_event(self, t_ns: int, event: object) -> None:
        """Not needed by the controller."""

    def on_link_stats(self, t_ns: int, stats: object) -> None:
        """Not needed by the controller."""

    def on_truth(self, t_ns: int, truth: object) -> None:
        """Not needed by the controller."""

    # -- draining -----------------------------------------------------------------------

    def _drain(self) -> None:
        """Process what the session's thread queued (caller holds the lock)."""
        while True:
            try:
                kind, item = self._inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "param_ack" and isinstance(item, ParamAck):
                self._on_param_ack(item)
            elif kind == "param_result" and isinstance(item, tuple):
                self._on_param_result(*item)
            elif kind == "command_result" and isinstance(item, Future):
                self._on_command_result(item)

    def _on_param_ack(self, ack: ParamAck) -> None:
        # Any OK ack says what the robot runs now: ours (its result follows through
        # the future), a session re-push after a reboot, or a PARAM_GET answer.
        if ack.status == ParamStatus.OK and ack.params != self._applied:
            if self._pending is None or self._pending.remember:
                self._set_applied(ack.params)
            else:
                self._applied = ack.params
            if self._pending is None:
                self._outcome = "applied"
                self._text = "parameters reported by the robot"
            self.revision += 1

    def _on_param_result(self, pending: _Pending, future: Future[ParamResult]) -> None:
        if self._pending is not pending:
            return  # an old request (superseded, or after a timeout of ours)
        self._pending = None
        try:
            result = future.result(timeout=0)
        except Exception as exc:  # the session failed the future
            self._outcome = "rejected"
            self._text = f"{pending.what}: {exc}"
            self.revision += 1
            return
        if result.outcome == "applied" and result.applied is not None:
            if pending.remember:
                self._set_applied(result.applied)
            else:
                self._applied = result.applied
            p = result.applied
            rtt = f" in {result.round_trip_s * 1e3:.0f} ms" if result.round_trip_s else ""
            self._outcome = "applied"
            pos = (
                f"K_x = {p.k_x:.4f}, K_xdot = {p.k_xdot:.4f}, "
                if mode_of(p) == POSITION_HOLD
                else ""
            )
            self._text = (
                f"{pending.what} applied{rtt}: robot echoed {pos}K1 = {p.k_phi:.4f}, "
                f"K2 = {p.k_phidot:.4f}, Q_angle = {p.kf_q_angle:g}, Q_bias = {p.kf_q_bias:g}, "
                f"R_measure = {p.kf_r:g}; runs {MODE_LABELS[mode_of(p)]}"
            )
            if pending.note:
                self._text += f" ({pending.note})"
        else:
            who = "station" if result.station_side else "robot"
            field = f", field {result.field}" if result.field else ""
            self._outcome = "rejected"
            self._text = f"{pending.what} {result.outcome} ({who}{field}): {result.reason}"
            if result.applied is not None:
                self._applied = result.applied
        self.revision += 1

    def _set_applied(self, params: Params) -> None:
        if self._applied is not None and params != self._applied:
            self._history.append(self._applied)
            del self._history[:-20]
        self._applied = params

    def _on_command_result(self, future: Future[CommandResult]) -> None:
        try:
            r = future.result(timeout=0)
        except Exception as exc:
            self._command_text = f"command failed: {exc}"
        else:
            if r.mode is not None:
                self._mode = int(r.mode)
            mode = f" (mode {r.mode.name})" if r.mode is not None else ""
            what = r.command.name
            if r.command == Command.NUDGE:
                what = f"NUDGE {self._nudge_cm:+.1f} cm"
            if r.ok:
                self._command_text = f"{what}: OK{mode}"
            else:
                who = "station" if r.station_side else "robot"
                status = f" {r.status.name}" if r.status is not None else ""
                self._command_text = f"{what} {r.outcome} by the {who}{status}: {r.reason}{mode}"
        self.revision += 1

    # -- reading ----------------------------------------------------------------------

    def param_state(self) -> ParamState:
        """The parameter cycle for display."""
        with self._lock:
            self._drain()
            return ParamState(
                self._outcome,
                self._text,
                self._applied,
                self._pending.params if self._pending else None,
                len(self._history),
            )

    @property
    def command_text(self) -> str:
        """The last command's outcome."""
        with self._lock:
            self._drain()
            return self._command_text

    @property
    def last_command(self) -> Command | None:
        """The command the command line is about; None for a simulation action or nothing yet.

        The page shows the line beside the control that sent it (Save in the Tune tab).
        """
        return self._last_command

    @property
    def live(self) -> bool:
        """Live tuning on/off."""
        return self._live

    @property
    def mode(self) -> int | None:
        """The robot's last reported mode."""
        return self._mode

    @property
    def encoder_fallback(self) -> int:
        """Dead wheels (1 left, 2 right, 3 both) in the firmware's 2-state fallback; 0: none."""
        return self._encoder_fallback

    def nudge_refusal(self) -> str | None:
        """Why a NUDGE would be refused now (one line), or None when the robot holds x."""
        with self._lock:
            self._drain()
            try:
                rules.check_nudge(self._mode, self._applied, self._encoder_fallback)
            except Refused as exc:
                return str(exc)
            return None

    def setpoint_m(self) -> float | None:
        """The position-hold setpoint in the position plot's x (m), None without a hold.

        From the session (``Session.position_hold``): where the hold began plus the
        accepted nudges. A link without it (a test robot) has no setpoint to show.
        """
        state_of = getattr(self._link, "position_hold", None)
        if not callable(state_of):
            return None
        state = state_of()
        origin = getattr(state, "origin_m", None)
        if not getattr(state, "active", False) or origin is None:
            return None
        return float(origin) + float(getattr(state, "setpoint_m", 0.0))

    # -- design previews (no side effects) -------------------------------------------

    def preview_lqr(self, q11: object, q22: object, r: object) -> GainPreview:
        """Check the widget values and design K; the reason says what is wrong."""
        try:
            a, b, c = rules.Q11.check(q11), rules.Q22.check(q22), rules.R.check(r)
        except Refused as exc:
            return _refused_preview(str(exc), PAPER)
        return self._designer.lqr(a, b, c)

    def preview_lqr4(
        self, q_x: object, q_xdot: object, q11: object, q22: object, r: object
    ) -> GainPreview:
        """The position-hold design (4 states) for the widget values."""
        try:
            qx, qv = rules.Q_X.check(q_x), rules.Q_XDOT.check(q_xdot)
            a, b, c = rules.Q11.check(q11), rules.Q22.check(q22), rules.R.check(r)
        except Refused as exc:
            return _refused_preview(str(exc), POSITION_HOLD)
        return self._designer.lqr4(qx, qv, a, b, c)

    def preview_k(self, k1: object, k2: object) -> GainPreview:
        """Check expert gains."""
        try:
            a, b = rules.K1.check(k1), rules.K2.check(k2)
        except Refused as exc:
            return _refused_preview(str(exc), PAPER)
        return self._designer.check_k(a, b)

    def preview_k4(self, k_x: object, k_xdot: object, k1: object, k2: object) -> GainPreview:
        """Check expert position-hold gains (K_x, K_xdot, K1, K2) on the 4-state model."""
        try:
            kx, kv = rules.K_X.check(k_x), rules.K_XDOT.check(k_xdot)
            a, b = rules.K1.check(k1), rules.K2.check(k2)
        except Refused as exc:
            return _refused_preview(str(exc), POSITION_HOLD)
        return self._designer.check_k4(kx, kv, a, b)

    # -- parameter actions -----------------------------------------------------------

    def _base(self) -> Params:
        return self._applied if self._applied is not None else Params.defaults()

    def _candidate(self, preview: GainPreview) -> Params:
        """The applied set with the preview's gains and weights (every field of its mode)."""
        if preview.reason is not None:
            raise Refused(preview.reason)
        assert preview.k1 is not None and preview.k2 is not None
        fields: dict[str, float] = {"k_phi": preview.k1, "k_phidot": preview.k2}
        if preview.q11 is not None and preview.q22 is not None and preview.r is not None:
            fields.update(q_phi=preview.q11, q_phidot=preview.q22, r=preview.r)
        # Both modes write all four position fields: 0 in the paper's mode, so a
        # switch back to 2-state leaves nothing of position hold on the robot.
        fields.update(
            k_x=preview.k_x, k_xdot=preview.k_xdot, q_x=preview.q_x, q_xdot=preview.q_xdot
        )
        return replace_params(self._base(), **fields)

    def _candidate_lqr(self, q11: object, q22: object, r: object) -> Params:
        return self._candidate(self.preview_lqr(q11, q22, r))

    def _candidate_lqr4(
        self, q_x: object, q_xdot: object, q11: object, q22: object, r: object
    ) -> Params:
        return self._candidate(self.preview_lqr4(q_x, q_xdot, q11, q22, r))

    def apply_lqr(self, q11: object, q22: object, r: object) -> str:
        """Apply the paper's design (Q11, Q22, R) -> K, position gains 0; returns the outcome."""
        with self._lock:
            self._drain()
            try:
                params = self._candidate_lqr(q11, q22, r)
            except Refused as exc:
                return self._refuse_action("LQR design", f"station refused: {exc}")
            return self._send(params, "LQR design")

    def apply_lqr4(self, q_x: object, q_xdot: object, q11: object, q22: object, r: object) -> str:
        """Apply the position-hold design: k_x, k_xdot, k_phi, k_phidot with q_x .. r."""
        with self._lock:
            self._drain()
            try:
                params = self._candidate_lqr4(q_x, q_xdot, q11, q22, r)
            except Refused as exc:
                return self._refuse_action("position-hold design", f"station refused: {exc}")
            return self._send(params, "position-hold design")

    def apply_k(self, k1: object, k2: object) -> str:
        """Apply expert gains K1, K2 (checked for stability first) in the paper's mode."""
        with self._lock:
            self._drain()
            try:
                params = self._candidate(self.preview_k(k1, k2))
            except Refused as exc:
                return self._refuse_action("K entry", f"station refused: {exc}")
            return self._send(params, "K entry")

    def apply_k4(
        self,
        k_x: object,
        k_xdot: object,
        k1: object,
        k2: object,
        *,
        q_x: object = 0.0,
        q_xdot: object = 0.0,
    ) -> str:
        """Apply expert position-hold gains; ``q_x``, ``q_xdot`` weight x in the robot's J."""
        with self._lock:
            self._drain()
            try:
                weights = {"q_x": rules.Q_X.check(q_x), "q_xdot": rules.Q_XDOT.check(q_xdot)}
                preview = self.preview_k4(k_x, k_xdot, k1, k2)
                params = replace_params(self._candidate(preview), **weights)
            except Refused as exc:
                return self._refuse_action("K entry (position hold)", f"station refused: {exc}")
            return self._send(params, "K entry (position hold)")

    def apply_kalman(self, q_angle: object, q_bias: object, r_measure: object) -> str:
        """Apply the Kalman tuning."""
        with self._lock:
            self._drain()
            try:
                a = rules.KF_Q_ANGLE.check(q_angle)
                b = rules.KF_Q_BIAS.check(q_bias)
                c = rules.KF_R.check(r_measure)
            except Refused as exc:
                return self._refuse_action("Kalman tuning", f"station refused: {exc}")
            params = replace_params(self._base(), kf_q_angle=a, kf_q_bias=b, kf_r=c)
            return self._send(params, "Kalman tuning")

    def load_params(self, text: object, name: object = "parameter file") -> str:
        """Apply a parameter file's text (``groundstation params save`` format) over the set.

        The file's fields replace the applied set's; it is checked like every set
        (bounds here, then the session's design check) and logged as ``ui.load``.
        """
        with self._lock:
            self._drain()
            what = f"parameter file {name}" if isinstance(name, str) else "parameter file"
            if not isinstance(text, str):
                return self._refuse_action(what, "station refused: a parameter file is text")
            try:
                params = params_from_toml(text, base=self._base(), where=what)
            except ParamsFileError as exc:
                return self._refuse_action(what, f"station refused: {exc}")
            return self._send(params, what, code="load")

    def revert(self) -> str:
        """Send the set that was applied before the last change."""
        with self._lock:
            self._drain()
            if not self._history:
                return self._refuse_action("revert", "nothing to revert to: no earlier applied set")
            previous = self._history.pop()
            text = self._send(previous, "revert", remember=False)
            if self._pending is None:  # not sent: keep it for the next try
                self._history.append(previous)
            return text

    def set_live(self, on: object) -> str:
        """Live tuning: the newest candidate is sent as the acks allow; returns the line."""
        with self._lock:
            try:
                self._live = rules.switch("Live", on)
            except Refused as exc:
                self._live = False
                self._live_candidate = None
                return self._refuse_action("live tuning", f"station refused: {exc}")
            self._live_candidate = None
            self._live_generation += 1
            self.revision += 1
            text = "live on" if self._live else "live off"
            self._log_action("live", "live tuning", "on" if self._live else "off")
            return text

    def live_lqr(self, q11: object, q22: object, r: object) -> None:
        """A slider moved in live mode: design the candidate for the next push.

        The values are checked here, at once; the design runs on the preview
        thread (newest values only) and becomes the candidate when it is done.
        """
        with self._lock:
            if not self._live:
                return
            try:
                a, b, c = rules.Q11.check(q11), rules.Q22.check(q22), rules.R.check(r)
            except Refused as exc:
                self._live_candidate = None
                self._reject(f"station refused: {exc}")
                return
            generation = self._live_generation
        who = current_operator()  # the design runs on another thread
        self.previews.submit(
            "live",
            lambda: self._live_design("live LQR", generation, self.preview_lqr, (a, b, c), who),
        )

    def live_lqr4(self, q_x: object, q_xdot: object, q11: object, q22: object, r: object) -> None:
        """A slider moved in live mode with position hold chosen (designed as ``live_lqr``)."""
        with self._lock:
            if not self._live:
                return
            try:
                values = (
                    rules.Q_X.check(q_x),
                    rules.Q_XDOT.check(q_xdot),
                    rules.Q11.check(q11),
                    rules.Q22.check(q22),
                    rules.R.check(r),
                )
            except Refused as exc:
                self._live_candidate = None
                self._reject(f"station refused: {exc}")
                return
            generation = self._live_generation
        who = current_operator()
        self.previews.submit(
            "live",
            lambda: self._live_design(
                "live position hold", generation, self.preview_lqr4, values, who
            ),
        )

    def _live_design(
        self,
        what: str,
        generation: int,
        design: Callable[..., GainPreview],
        values: tuple[float, ...],
        who: Operator | None,
    ) -> None:
        """On the preview thread: the design outside the lock, then the candidate under it."""
        preview = design(*values)
        with self._lock:
            if not self._live or generation != self._live_generation:
                return  # live was switched off (or off and on) meanwhile
            try:
                self._live_candidate = (what, self._candidate(preview), who)
            except Refused as exc:
                self._live_candidate = None
                self._reject(f"station refused: {exc}")

    def tick(self) -> None:
        """Results, timeouts and live pushes (called by the UI loop, ~30 Hz)."""
        with self._lock:
            self._drain()
            now = self._clock()
            cand = self._live_candidate
            if (
                self._live
                and cand is not None
                and self._pending is None
                and now - self._last_live_send_s >= self._live_period_s
            ):
                self._live_candidate = None
                if cand[1] != self._applied:
                    self._last_live_send_s = now
                    self._send(cand[1], cand[0], who=cand[2])

    def _send(
        self,
        params: Params,
        what: str,
        *,
        remember: bool = True,
        who: Operator | None = None,
        code: str | None = None,
    ) -> str:
        who = who if who is not None else current_operator()
        if self._pending is not None:
            reason = f"{what}: the previous set is still waiting for its ack"
            return self._refuse_action(what, reason, who=who)
        try:
            future = self._link.submit_params(params)
        except DesignError as exc:  # the session's own station-side check
            return self._refuse_action(what, f"station refused: {exc}", who=who)
        except Exception as exc:  # the link's error: a line, never a traceback
            logger.warning("sending parameters failed: %s", exc)
            return self._refuse_action(what, f"{what}: not sent: {exc}", who=who)
        switch = self._mode_switch_text(params)
        pending = _Pending(params, what, future, remember, switch)
        self._pending = pending
        self._outcome = "pending"
        self._text = f"{what} pending: {_gains_text(params)}" + (f" ({switch})" if switch else "")
        self.revision += 1
        code = code or ("revert" if not remember else "apply")
        self._log_action(code, what, f"sent {_gains_text(params)}" + _kalman_text(params), who=who)
        # Runs at once if already resolved, else on the session's thread: queue only.
        future.add_done_callback(lambda f: self._inbox.put(("param_result", (pending, f))))
        self._drain()
        return self._text

    def _mode_switch_text(self, params: Params) -> str:
        """Log a change of control law; '' when the law stays (caller holds the lock).

        Allowed while ARMED: the firmware makes it bumpless (x is re-zeroed when
        position hold turns on, so the robot holds where it is instead of
        driving back to where it was armed).
        """
        before = mode_of(self._base())
        after = mode_of(params)
        if before == after:
            return ""
        armed = self._mode == Mode.ARMED
        text = f"switch {MODE_LABELS[before]} -> {MODE_LABELS[after]}" + (
            " while ARMED" if armed else ""
        )
        logger.info("control mode %s", text)
        emit = getattr(self._link, "emit", None)
        if callable(emit):  # the session's event log (and the recording)
            emit("info", OPERATOR_SOURCE, "control_mode", text)
        return text

    def _reject(self, reason: str) -> str:
        self._outcome = "rejected"
        self._text = reason
        self.revision += 1
        return reason

    def _refuse_action(self, what: str, reason: str, *, who: Operator | None = None) -> str:
        """A refused parameter action: the Tune line, and its line in the event log."""
        self._log_action("refused", what, reason, who=who, level="warning")
        return self._reject(reason)

    def _log_action(
        self,
        code: str,
        what: str,
        outcome: str,
        *,
        who: Operator | None = None,
        level: Literal["info", "warning"] = "info",
    ) -> None:
        """One operator action in the session's event log: what, by whom, and its outcome."""
        emit = getattr(self._link, "emit", None)
        if callable(emit):  # the session's event log (and the recording)
            emit(level, OPERATOR_SOURCE, code, action_line(what, outcome, who))

    # -- commands --------------------------------------------------------------------

    def command(self, command: Command) -> str:
        """Send a command if the robot's mode allows it; returns the outcome line."""
        with self._lock:
            self._drain()
            self._last_command = command if isinstance(command, Command) else None
            if not isinstance(command, Command):
                self._command_text = f"station refused: {command!r} is not a command"
                self.revision += 1
                self._log_action("refused", "command", self._command_text, level="warning")
                return self._command_text
            try:
                rules.check_command(command, self._mode)
                if command == Command.SAVE_PARAMS and self._pending is not None:
                    msg = "SAVE refused: a parameter set is still pending"
                    raise Refused(msg)
            except Refused as exc:
                self._command_text = f"station refused: {exc}"
                self.revision += 1
                self._log_action("refused", command.name, self._command_text, level="warning")
                return self._command_text
            try:
                future = self._link.submit_command(command)
            except Exception as exc:
                logger.warning("sending %s failed: %s", command.name, exc)
                self._command_text = f"{command.name}: not sent: {exc}"
                self.revision += 1
                self._log_action("refused", command.name, self._command_text, level="warning")
                return self._command_text
            self._command_text = f"{command.name} sent, waiting for the ack"
            self.revision += 1
            self._log_action(command.name.lower(), command.name, "sent")
            future.add_done_callback(lambda f: self._inbox.put(("command_result", f)))
            self._drain()
            return self._command_text

    def nudge(self, distance_cm: object, direction: object) -> str:
        """Move the position-hold setpoint by ``direction`` (+1 forward, -1 back) x the field.

        The distance is checked like every value (finite, within +-NUDGE_MAX_M), and
        the robot must hold its position (ARMED, position hold applied, no encoder
        fallback); the session and the firmware check again.
        """
        with self._lock:
            self._drain()
            self._last_command = Command.NUDGE
            try:
                arg_cm = rules.direction("NUDGE", direction) * rules.NUDGE_CM.check(distance_cm)
                if arg_cm == 0.0:
                    msg = "NUDGE of 0 cm moves nothing"
                    raise Refused(msg)
                rules.check_nudge(self._mode, self._applied, self._encoder_fallback)
            except Refused as exc:
                self._command_text = f"station refused: {exc}"
                self.revision += 1
                self._log_action("refused", "NUDGE", self._command_text, level="warning")
                return self._command_text
            try:
                future = self._link.submit_command(Command.NUDGE, arg=arg_cm / 100.0)
            except Exception as exc:
                logger.warning("sending NUDGE failed: %s", exc)
                self._command_text = f"NUDGE: not sent: {exc}"
                self.revision += 1
                self._log_action("refused", "NUDGE", self._command_text, level="warning")
                return self._command_text
            self._nudge_cm = arg_cm
            self._command_text = f"NUDGE {arg_cm:+.1f} cm sent, waiting for the ack"
            self.revision += 1
            self._log_action("nudge", f"NUDGE {arg_cm:+.1f} cm", "sent")
            future.add_done_callback(lambda f: self._inbox.put(("command_result", f)))
            self._drain()
            return self._command_text

    # -- simulation --------------------------------------------------------------------

    def sim_push(self, rate_rad_s: object) -> str:
        """Push the simulated robot (an instant change of phi_dot)."""
        return self._sim_action("push", rules.PUSH_RAD_S, rate_rad_s)

    def sim_tilt(self, tilt_deg: object) -> str:
        """Set the simulated robot's tilt."""
        return self._sim_action("set tilt", rules.TILT_DEG, tilt_deg)

    def sim_reset(self) -> str:
        """Put the simulated robot back at its start."""
        return self._sim_action("reset", None, None)

    def _sim_action(self, what: str, rng: rules.Range | None, value: object) -> str:
        with self._lock:
            self._last_command = None
            sim = self._sim
            if sim is None:
                self._command_text = f"station refused: {what} exists only in simulation"
                self.revision += 1
                self._log_action("refused", what, self._command_text, level="warning")
                return self._command_text
            try:
                v = rng.check(value) if rng is not None else 0.0
            except Refused as exc:
                self._command_text = f"station refused: {exc}"
                self.revision += 1
                self._log_action("refused", what, self._command_text, level="warning")
                return self._command_text
        try:
            if what == "push":
                sim.push(v)
            elif what == "set tilt":
                sim.set_tilt(v)
            else:
                sim.reset()
        except Exception as exc:
            logger.warning("simulation %s failed: %s", what, exc)
            text = f"simulation {what} failed: {exc}"
            self._log_action("refused", what, text, level="warning")
        else:
            size = f" {v:g} {_SIM_UNITS.get(what, '')}".rstrip() if rng is not None else ""
            text = f"simulation: {what}" + (f" {v:g}" if rng is not None else "") + " done"
            # After the robot took it: the push's line is when the push happened.
            self._log_action(what.replace(" ", "_"), f"simulation {what}{size}", "done")
        with self._lock:
            self._command_text = text
            self.revision += 1
        return text


def _refused_preview(reason: str, mode: ControlMode) -> GainPreview:
    return GainPreview(None, None, None, None, None, (), False, None, None, None, reason, mode=mode)


_SIM_UNITS = {"push": "rad/s", "set tilt": "deg"}


def _kalman_text(p: Params) -> str:
    return f", Q_angle = {p.kf_q_angle:g}, Q_bias = {p.kf_q_bias:g}, R_measure = {p.kf_r:g}"


def _gains_text(p: Params) -> str:
    text = f"K1 = {p.k_phi:.4f}, K2 = {p.k_phidot:.4f}"
    if mode_of(p) == POSITION_HOLD:
        text = f"K_x = {p.k_x:.4f}, K_xdot = {p.k_xdot:.4f}, " + text
    return text


def _f32(x: float) -> float:
    packed: float = struct.unpack("<f", struct.pack("<f", x))[0]
    return packed


def replace_params(base: Params, **fields: float) -> Params:
    """``base`` with ``fields`` replaced, f32 values rounded as the wire rounds them."""
    rounded = {k: _f32(v) if isinstance(v, float) else v for k, v in fields.items()}
    return msgspec.structs.replace(base, **rounded)


def params_close(a: Params, b: Params, rel: float = 1e-6) -> bool:
    """Equal up to f32 rounding (the robot echoes f32 values)."""
    for x, y in zip(msgspec.structs.astuple(a), msgspec.structs.astuple(b), strict=True):
        if not math.isclose(float(x), float(y), rel_tol=rel, abs_tol=1e-9):
            return False
    return True
