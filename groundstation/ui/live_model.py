"""What the live page shows, kept by the UI as a ``SessionListener``.

The session calls :class:`LiveModel` from its own thread for every frame; the
UI's update loop reads consistent copies from it at its own, fixed rate. So
the per-frame cost is a handful of numpy element writes under a lock, and all
the expensive work (decimation, messages to browsers) happens at 20-30 Hz,
not at the 500 Hz of the telemetry.

Time base: plots use the robot's clock (``t_us`` unwrapped), because station
receive times come in bursts (one pty read holds several frames) and would
draw staircases. Simulation truth arrives with station receive times and is
mapped onto the robot's clock with the smallest observed delay.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from groundstation.link.stats import LinkStats
from groundstation.listener import SimTruth, StationEvent
from protocol.messages import CommandAck, Event, Hello, ParamAck, Params, Telemetry
from protocol.spec import EventCode, Mode

if TYPE_CHECKING:
    from protocol.codec import Received

FloatArray = npt.NDArray[np.float64]

#: Telemetry columns kept per frame, in ring order.
COLUMNS = (
    "t_s",
    "acc_angle_deg",
    "gyro_rate_dps",
    "kf_angle_deg",
    "kf_bias_dps",
    "u",
    "J",
    "x_m",
    "x_dot_mps",
)
_COL = {name: i for i, name in enumerate(COLUMNS)}
_U32 = 1 << 32
#: x_dot is the slope of x over this many frames (20 ms at 500 Hz): one encoder
#: count over one frame would be a 34 mm/s step, over ten it is 3.4 mm/s.
XDOT_SPAN_FRAMES = 10
#: A jump of the robot clock longer than this is a reboot, not a gap.
_MAX_GAP_US = 5_000_000


@dataclass(frozen=True, slots=True)
class Window:
    """A copy of the most recent telemetry, oldest first.

    ``first_index`` is the absolute index of the first row (frames since the
    model started), for decimation buckets that do not move.
    """

    first_index: int
    data: FloatArray  # shape (len(COLUMNS), n)
    truth_t_s: FloatArray
    truth_phi_deg: FloatArray
    truth_x_m: FloatArray

    def col(self, name: str) -> FloatArray:
        """One column by name (see ``COLUMNS``)."""
        column: FloatArray = self.data[_COL[name]]
        return column

    @property
    def size(self) -> int:
        """Number of rows."""
        return int(self.data.shape[1])


@dataclass(frozen=True, slots=True)
class LiveStatus:
    """The latest scalar state, copied at once."""

    frames: int
    telemetry: Telemetry | None
    hello: Hello | None
    link: LinkStats | None
    last_param_ack: ParamAck | None
    applied: Params | None
    last_command_ack: CommandAck | None
    truth: SimTruth | None
    x_m: float
    x_dot_mps: float
    encoder_fallback: int  # dead wheels (1 left, 2 right, 3 both) while the 2-state fallback runs
    arm_state: tuple[float, float] | None  # (phi_rad, phi_dot_rad_s) when last armed
    events: tuple[tuple[float, str, str], ...]  # (t_s, level, text), newest last
    robot_events: tuple[Event, ...]
    t_received_s: float  # station time of the last frame (monotonic, s)


@dataclass(slots=True)
class _Ring:
    capacity: int
    data: FloatArray = field(init=False)
    count: int = 0

    def __post_init__(self) -> None:
        self.data = np.full((len(COLUMNS), self.capacity), np.nan)

    def tail(self, n: int) -> tuple[int, FloatArray]:
        n = min(n, self.count, self.capacity)
        end = self.count % self.capacity
        start = (self.count - n) % self.capacity
        if n == 0:
            return self.count, self.data[:, :0].copy()
        if start < end:
            out = self.data[:, start:end].copy()
        else:
            out = np.concatenate((self.data[:, start:], self.data[:, :end]), axis=1)
        return self.count - n, out


class LiveModel:
    """A ``SessionListener`` that keeps what the live page draws.

    Parameters
    ----------
    capacity : int
        Telemetry rows kept (default 32768: 65 s at 500 Hz, enough for the
        10 s plots and a Kalman preview over the last seconds).

    """

    def __init__(self, capacity: int = 32768) -> None:
        self._lock = threading.Lock()
        self._ring = _Ring(capacity)
        self._truth = np.full((3, 8192), np.nan)
        self._truth_count = 0
        self._last_t_us: int | None = None
        self._t_s = 0.0
        self._mcu_minus_recv_s: float | None = None
        self._telemetry: Telemetry | None = None
        self._hello: Hello | None = None
        self._link: LinkStats | None = None
        self._param_ack: ParamAck | None = None
        self._applied: Params | None = None
        self._command_ack: CommandAck | None = None
        self._truth_latest: SimTruth | None = None
        self._x_m = 0.0
        self._x_dot_mps = 0.0
        self._encoder_fallback = 0
        self._arm_state: tuple[float, float] | None = None
        self._events: collections.deque[tuple[float, str, str]] = collections.deque(maxlen=200)
        self._robot_events: collections.deque[Event] = collections.deque(maxlen=50)
        self._t_received = 0.0
        self._t0_mono = time.monotonic()

    # -- SessionListener ------------------------------------------------------------

    def on_received(self, t_ns: int, received: Received) -> None:
        """Store one frame (called from the session's thread)."""
        msg = received.message
        if isinstance(msg, Telemetry):
            self._on_telemetry(t_ns, msg)
            return
        with self._lock:
            if isinstance(msg, Hello):
                self._hello = msg
            elif isinstance(msg, ParamAck):
                self._param_ack = msg
                self._applied = msg.params
            elif isinstance(msg, CommandAck):
                self._command_ack = msg
            elif isinstance(msg, Event):
                self._robot_events.append(msg)
                if msg.code == EventCode.ENCODER_FALLBACK:
                    self._encoder_fallback = msg.arg or 3

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        """Keep the last station events for the log panel."""
        with self._lock:
            self._events.append((time.monotonic() - self._t0_mono, event.level, event.text))

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        """Keep the latest link statistics."""
        with self._lock:
            self._link = stats

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        """Store the simulated plant's state on the robot's time line."""
        with self._lock:
            self._truth_latest = truth
            offset = self._mcu_minus_recv_s
            if offset is None:
                return
            i = self._truth_count % self._truth.shape[1]
            self._truth[0, i] = t_ns * 1e-9 + offset
            self._truth[1, i] = truth.phi_deg
            self._truth[2, i] = truth.x_m
            self._truth_count += 1

    # -- reading --------------------------------------------------------------------

    def window(self, seconds: float) -> Window:
        """The telemetry of the last ``seconds`` (robot clock) and the truth over it."""
        with self._lock:
            rate_hz = 1000.0
            if self._hello is not None and self._hello.loop_hz > 0:
                rate_hz = float(self._hello.loop_hz)
            first, data = self._ring.tail(int(seconds * rate_hz * 1.1) + 2)
            n_t = min(self._truth_count, self._truth.shape[1])
            end = self._truth_count % self._truth.shape[1]
            truth = np.roll(self._truth, -end, axis=1)[:, -n_t:] if n_t else self._truth[:, :0]
            truth = truth.copy()
        if data.shape[1]:
            t_end = data[0, -1]
            keep = data[0] >= t_end - seconds
            skip = int(np.argmax(keep)) if not keep.all() else 0
            data = data[:, skip:]
            first += skip
            if truth.shape[1]:
                truth = truth[:, truth[0] >= t_end - seconds]
        return Window(first, data, truth[0], truth[1], truth[2])

    def status(self) -> LiveStatus:
        """The latest scalar state."""
        with self._lock:
            return LiveStatus(
                frames=self._ring.count,
                telemetry=self._telemetry,
                hello=self._hello,
                link=self._link,
                last_param_ack=self._param_ack,
                applied=self._applied,
                last_command_ack=self._command_ack,
                truth=self._truth_latest,
                x_m=self._x_m,
                x_dot_mps=self._x_dot_mps,
                encoder_fallback=self._encoder_fallback,
                arm_state=self._arm_state,
                events=tuple(self._events),
                robot_events=tuple(self._robot_events),
                t_received_s=self._t_received,
            )

    def now_s(self) -> float:
        """The model's clock (monotonic s since it started), as in ``t_received_s``."""
        return time.monotonic() - self._t0_mono

    def note(self, level: str, text: str) -> None:
        """Add a UI-side line to the event log."""
        with self._lock:
            self._events.append((time.monotonic() - self._t0_mono, level, text))

    # -- internals ------------------------------------------------------------------

    def _on_telemetry(self, t_ns: int, tm: Telemetry) -> None:
        with self._lock:
            if self._last_t_us is None:
                self._t_s = 0.0
            else:
                dt_us = (tm.t_us - self._last_t_us) % _U32
                if dt_us > _MAX_GAP_US:  # a reboot: keep the time line monotonic
                    dt_us = 2000
                self._t_s += dt_us * 1e-6
            self._last_t_us = tm.t_us
            # Smallest delay wins: the running max of (robot - station) clock,
            # relaxed slowly (1 us per frame) to follow drift.
            diff = self._t_s - t_ns * 1e-9
            if self._mcu_minus_recv_s is None or diff > self._mcu_minus_recv_s:
                self._mcu_minus_recv_s = diff
            else:
                self._mcu_minus_recv_s -= 1e-6
            params = self._applied
            cpr = params.enc_cpr if params is not None else 1496
            radius_m = params.wheel_radius_m if params is not None else 0.0325
            x_m = (tm.enc_left + tm.enc_right) * 0.5 / max(cpr, 1) * 2.0 * math.pi * radius_m
            self._x_m = x_m
            prev = self._telemetry
            if tm.mode != Mode.ARMED:  # the firmware's fallback lasts until ARMED is left
                self._encoder_fallback = 0
            if tm.mode == Mode.ARMED and (prev is None or prev.mode != Mode.ARMED):
                # x0 for the optimal cost x0'Px0 shown beside J.
                self._arm_state = (math.radians(tm.kf_angle_deg), math.radians(tm.gyro_rate_dps))
            self._telemetry = tm
            self._t_received = time.monotonic() - self._t0_mono
            ring = self._ring
            i = ring.count % ring.capacity
            d = ring.data
            d[0, i] = self._t_s
            d[1, i] = tm.acc_angle_deg
            d[2, i] = tm.gyro_rate_dps
            d[3, i] = tm.kf_angle_deg
            d[4, i] = tm.kf_bias_dps
            d[5, i] = tm.u
            d[6, i] = tm.J
            d[7, i] = x_m
            x_dot = 0.0
            if ring.count >= XDOT_SPAN_FRAMES:
                j = (ring.count - XDOT_SPAN_FRAMES) % ring.capacity
                dt_s = self._t_s - d[0, j]
                if dt_s > 0.0:
                    x_dot = float((x_m - d[7, j]) / dt_s)
            d[8, i] = x_dot
            self._x_dot_mps = x_dot
            ring.count += 1
