"""The whole-session overview: low-rate series and the session's key numbers.

Review needs link health, J and parameters over a whole session in well under
a second, but those sparse topics share chunks with the 500 Hz ones: reading
them alone decompresses the whole file (40 s for an hour, MCAP-NOTES.md). So
the recorder keeps them in memory as it goes and writes them at finish as one
attachment, ``overview.json`` (media type ``application/json``), of the
``Overview`` format below; salvage and the reader rebuild it from the
messages when it is missing.

Definitions (the numbers ``inspect`` prints). The tilt is the simulator's
true tilt (``/sim/truth`` ``phi_deg``) when the recording has it, else the
robot's Kalman estimate (``kf_angle_deg``); ``summary.tilt_source`` says which.
The estimate lags the truth after a push (a recovery on it reads longer).

- release: the first telemetry frame of each stretch in mode ``armed``.
- in band: ``|tilt| < SETTLE_BAND_DEG`` (1 deg).
- settling time of a release: from the release to the start of the last
  in-band stretch of its window; the window runs from the release to the first
  push, disarm, fault or the end of the recording. Settled only if that
  stretch lasts at least ``SETTLE_HOLD_S`` (0.5 s) and the window did not end
  in a fault ("for good": it never leaves the band again before the window
  ends).
- push recovery: the same, from a push event (a ``/log`` entry whose name
  ends in ``.push``) to the start of the last in-band stretch before the
  next push, disarm, fault or the end.
- max tilt: the largest ``|tilt|`` while armed (of a window: within it).
- steady max tilt of a release: the largest ``|tilt|`` from
  ``STEADY_AFTER_S`` (3 s) after the release to the end of its window: how
  still it stands once the release is over.
- J at the end: the last ``J`` of a frame while armed (J restarts at each arm).

Times are station receive times (``log_time``); ``t_s`` fields are seconds
since ``t0_ns``, the first message of the session.
"""

from __future__ import annotations

import math
from typing import Any, Final

import msgspec

__all__ = [
    "OVERVIEW_MEDIA_TYPE",
    "OVERVIEW_NAME",
    "OVERVIEW_TOPICS",
    "SETTLE_BAND_DEG",
    "SETTLE_HOLD_S",
    "STEADY_AFTER_S",
    "TILT_FROM_ESTIMATE",
    "TILT_FROM_TRUTH",
    "EventEntry",
    "LinkSeries",
    "Overview",
    "OverviewBuilder",
    "OverviewSummary",
    "ParamChange",
    "PushRecovery",
    "Release",
    "TelemetryBins",
    "decode_overview",
]

OVERVIEW_TOPICS: Final = frozenset({"/telemetry", "/link", "/params", "/log", "/sim/truth"})
"""The topics ``OverviewBuilder.feed`` rebuilds an overview from (the others it ignores)."""
OVERVIEW_NAME: Final = "overview.json"
OVERVIEW_MEDIA_TYPE: Final = "application/json"
OVERVIEW_FORMAT: Final = "groundstation.overview"
OVERVIEW_VERSION: Final = 1
SETTLE_BAND_DEG: Final = 1.0
SETTLE_HOLD_S: Final = 0.5
STEADY_AFTER_S: Final = 3.0
MAX_EVENTS: Final = 20_000
"""Events kept in the overview; a flood beyond this is counted, not stored."""

TILT_FROM_ESTIMATE: Final = "kf_angle_deg"
"""The robot's Kalman tilt in ``/telemetry`` (a real robot's only one)."""
TILT_FROM_TRUTH: Final = "sim_truth"
"""The simulator's true tilt, ``phi_deg`` in ``/sim/truth`` (used whenever a recording has it)."""

_NS: Final = 1_000_000_000
_NEVER: Final = 2**63


class TelemetryBins(msgspec.Struct, kw_only=True):
    """Telemetry decimated to one bin per ``bin_s``: min/max envelopes, last J and mode."""

    t_s: list[float] = msgspec.field(default_factory=list)
    frames: list[int] = msgspec.field(default_factory=list)
    angle_deg_min: list[float] = msgspec.field(default_factory=list)
    angle_deg_max: list[float] = msgspec.field(default_factory=list)
    u_min: list[float] = msgspec.field(default_factory=list)
    u_max: list[float] = msgspec.field(default_factory=list)
    J_min: list[float] = msgspec.field(default_factory=list)
    J_max: list[float] = msgspec.field(default_factory=list)
    J_last: list[float] = msgspec.field(default_factory=list)
    """NaN/inf frames are left out of the envelopes; a bin without a finite frame is left out."""
    mode: list[str] = msgspec.field(default_factory=list)


class LinkSeries(msgspec.Struct, kw_only=True):
    """Every ``/link`` message (one a second)."""

    t_s: list[float] = msgspec.field(default_factory=list)
    connected: list[bool] = msgspec.field(default_factory=list)
    frames: list[int] = msgspec.field(default_factory=list)
    frames_per_s: list[float] = msgspec.field(default_factory=list)
    lost: list[int] = msgspec.field(default_factory=list)
    crc_errors: list[int] = msgspec.field(default_factory=list)
    framing_errors: list[int] = msgspec.field(default_factory=list)
    latency_ms_p50: list[float] = msgspec.field(default_factory=list)
    latency_ms_p99: list[float] = msgspec.field(default_factory=list)
    """A sample with a non-finite value is left out (JSON has no NaN)."""


class ParamChange(msgspec.Struct, kw_only=True):
    """A ``/params`` message: an applied parameter set."""

    t_s: float
    hash: int
    k1: float
    k2: float
    q11: float
    q22: float
    r: float
    kf_q_angle: float
    kf_q_bias: float
    kf_r: float
    loop_hz: int


class EventEntry(msgspec.Struct, kw_only=True):
    """A ``/log`` entry (level as ``foxglove.Log``: 1 debug .. 4 error)."""

    t_s: float
    level: int
    name: str
    message: str


class Release(msgspec.Struct, kw_only=True):
    """One arming (release) and whether the robot settled after it."""

    t_s: float
    settled: bool
    settling_time_s: float | None
    max_tilt_deg: float
    ended: str
    """What closed the window: ``push``, ``disarm``, ``fault`` or ``end``."""
    max_tilt_steady_deg: float | None = None
    """Largest tilt from ``STEADY_AFTER_S`` after the release on (None: the window was shorter)."""


class PushRecovery(msgspec.Struct, kw_only=True):
    """One push and whether the robot recovered from it."""

    t_s: float
    recovered: bool
    recovery_time_s: float | None
    max_tilt_deg: float
    ended: str


class Drift(msgspec.Struct, kw_only=True):
    """How far the robot travelled during one armed stretch (wheel position from the encoders)."""

    t_s: float
    armed_s: float
    start_x_m: float
    end_x_m: float
    drift_m: float
    """End minus start: where it ended up relative to where it was released."""
    max_away_m: float
    """Largest |x - start| while armed (a push carries it away, position hold brings it back)."""
    ended: str


class OverviewSummary(msgspec.Struct, kw_only=True):
    """The session's key numbers (see the module docstring for definitions)."""

    telemetry_frames: int = 0
    armed_s: float = 0.0
    max_tilt_deg: float | None = None
    J_end: float | None = None
    settling_time_s: float | None = None
    releases: list[Release] = msgspec.field(default_factory=list)
    pushes: list[PushRecovery] = msgspec.field(default_factory=list)
    drifts: list[Drift] = msgspec.field(default_factory=list)
    seq_lost: int = 0
    seq_resyncs: int = 0
    link_lost: int | None = None
    link_crc_errors: int | None = None
    link_framing_errors: int | None = None
    firmware: str | None = None
    tilt_source: str = TILT_FROM_ESTIMATE
    """Which tilt the numbers use: ``TILT_FROM_TRUTH`` or ``TILT_FROM_ESTIMATE``."""


class Overview(msgspec.Struct, kw_only=True):
    """The ``overview.json`` attachment."""

    format: str = OVERVIEW_FORMAT
    version: int = OVERVIEW_VERSION
    t0_ns: int = 0
    t_end_ns: int = 0
    bin_s: float = 1.0
    rebuilt: bool = False
    """True when salvage or the reader rebuilt it from the messages."""
    telemetry: TelemetryBins = msgspec.field(default_factory=TelemetryBins)
    link: LinkSeries = msgspec.field(default_factory=LinkSeries)
    params: list[ParamChange] = msgspec.field(default_factory=list)
    events: list[EventEntry] = msgspec.field(default_factory=list)
    events_dropped: int = 0
    summary: OverviewSummary = msgspec.field(default_factory=OverviewSummary)


_DECODER: Final = msgspec.json.Decoder(Overview)


def _number(value: Any) -> float:
    """A JSON number; null (how msgspec writes NaN) reads back as NaN."""
    return math.nan if value is None else float(value)


def decode_overview(data: bytes) -> Overview:
    """Parse an ``overview.json`` attachment.

    Parameters
    ----------
    data : bytes
        The attachment's data.

    Returns
    -------
    Overview
        The validated overview.

    Raises
    ------
    msgspec.ValidationError, msgspec.DecodeError
        When the data is not an overview of this format.

    """
    overview = _DECODER.decode(data)
    if overview.format != OVERVIEW_FORMAT:
        msg = f"not a groundstation overview (format {overview.format!r})"
        raise msgspec.ValidationError(msg)
    return overview


class OverviewBuilder:
    """Accumulates the overview while recording (or while re-reading a file).

    Every method takes the station receive time ``t_ns`` (ns since the Unix
    epoch). ``telemetry`` is on the per-frame path: it appends to the open
    bin's lists (reduced with the builtin ``min``/``max`` once per bin) and
    tracks one analysis window: the release window and push windows never
    overlap (a push closes the release window), so one suffices.
    Call ``build`` once, at the end.

    Parameters
    ----------
    bin_s : float
        Width of a telemetry bin (s).

    """

    def __init__(self, bin_s: float = 1.0) -> None:
        self._bin_ns = round(bin_s * _NS)
        self._bin_s = bin_s
        self._t0_ns: int | None = None
        self._t_end_ns = 0
        self._tel = TelemetryBins()
        self._link = LinkSeries()
        self._params: list[ParamChange] = []
        self._events: list[EventEntry] = []
        self._events_dropped = 0
        self._summary = OverviewSummary()
        # The open telemetry bin.
        self._bin_end_ns = -1
        self._bin_start_ns = 0
        self._angles: list[float] = []
        self._us: list[float] = []
        self._js: list[float] = []
        self._mode = ""
        # Analysis.
        self._armed = False
        self._armed_since_ns = 0
        self._armed_ns = 0
        self._last_t_ns = 0
        self._j_end: float | None = None
        self._window: str | None = None
        """``release`` or ``push`` while a window is open."""
        self._window_start_ns = 0
        self._window_max_deg = 0.0
        self._steady_from_ns = _NEVER
        """Steady max tilt from here (a release window's start + STEADY_AFTER_S)."""
        self._steady_max_deg: float | None = None
        self._stretch_ns: int | None = None
        # (station ns, simulator ns) of the newest /sim/truth sample: windows are timed on
        # the simulator's clock, which a free-running simulator runs faster than the wall
        self._sim_anchor: tuple[int, int] | None = None
        self._window_start_clock_ns = 0
        """Start of the current in-band stretch while armed (None: out of band)."""
        self._tilt_from_truth = False
        self._x_start: float | None = None
        self._x_last = 0.0
        self._x_away = 0.0

    def _t(self, t_ns: int) -> float:
        if self._t0_ns is None:
            self._t0_ns = t_ns
        self._t_end_ns = max(self._t_end_ns, t_ns)
        return round((t_ns - self._t0_ns) / _NS, 6)

    def _close_bin(self) -> None:
        angles = self._angles
        if not angles:
            return
        tel = self._tel
        assert self._t0_ns is not None
        envelopes = []
        for values in (angles, self._us, self._js):
            lo, hi = min(values), max(values)
            if not (math.isfinite(lo) and math.isfinite(hi)):
                # NaN poisons min/max and JSON has no NaN: the envelope of the finite frames.
                finite = [v for v in values if math.isfinite(v)]
                if not finite:
                    self._angles, self._us, self._js = [], [], []
                    return
                lo, hi = min(finite), max(finite)
            envelopes.append((lo, hi))
        last = next((v for v in reversed(self._js) if math.isfinite(v)), envelopes[2][1])
        tel.t_s.append(round((self._bin_start_ns - self._t0_ns) / _NS, 6))
        tel.frames.append(len(angles))
        tel.angle_deg_min.append(envelopes[0][0])
        tel.angle_deg_max.append(envelopes[0][1])
        tel.u_min.append(envelopes[1][0])
        tel.u_max.append(envelopes[1][1])
        tel.J_min.append(envelopes[2][0])
        tel.J_max.append(envelopes[2][1])
        tel.J_last.append(last)
        tel.mode.append(self._mode)
        self._summary.telemetry_frames += len(angles)
        self._angles, self._us, self._js = [], [], []

    def _next_bin(self, t_ns: int) -> None:
        self._close_bin()
        if self._t0_ns is None:
            self._t0_ns = t_ns
        k = (t_ns - self._t0_ns) // self._bin_ns
        self._bin_start_ns = self._t0_ns + k * self._bin_ns
        self._bin_end_ns = self._bin_start_ns + self._bin_ns

    def telemetry(  # noqa: PLR0917 (the per-frame path: positional on purpose)
        self, t_ns: int, angle_deg: float, u: float, j: float, mode: str, x_m: float = math.nan
    ) -> None:
        """One control-loop frame (``x_m``: wheel position, NaN when unknown)."""
        if t_ns >= self._bin_end_ns:
            self._next_bin(t_ns)
        self._angles.append(angle_deg)
        self._us.append(u)
        self._js.append(j)
        if mode != self._mode:
            self._mode_change(t_ns, mode)
        self._last_t_ns = t_ns
        if not self._armed:
            return
        self._j_end = j
        if not self._tilt_from_truth:
            self._tilt(self._clock(t_ns), abs(angle_deg))
        if not math.isnan(x_m):
            if self._x_start is None:
                self._x_start = x_m
            self._x_away = max(self._x_away, abs(x_m - self._x_start))
            self._x_last = x_m

    def _clock(self, t_ns: int) -> int:
        """A station time on the clock windows are timed by: the simulator's when known.

        Between /sim/truth samples the simulator is taken to run at the wall's pace; a
        real robot's session has no truth and is timed by the station (both run in real
        time there).
        """
        anchor = self._sim_anchor
        if anchor is None:
            return t_ns
        return anchor[1] + (t_ns - anchor[0])

    def _tilt(self, t_ns: int, tilt: float) -> None:
        """One |tilt| sample while armed (``t_ns`` on the windows' clock, ``_clock``)."""
        self._window_max_deg = max(self._window_max_deg, tilt)
        if t_ns >= self._steady_from_ns:
            self._steady_max_deg = max(self._steady_max_deg or 0.0, tilt)
        if not tilt < SETTLE_BAND_DEG:  # NaN counts as out of band
            self._stretch_ns = None
        elif self._stretch_ns is None:
            self._stretch_ns = t_ns

    def truth(self, t_ns: int, phi_deg: float, t_sim_s: float | None = None) -> None:
        """The simulator's true tilt: from the first sample on, the tilt the numbers use.

        ``t_sim_s`` (the simulator's clock) times the windows from then on.
        """
        self._t(t_ns)
        if not self._tilt_from_truth:
            self._tilt_from_truth = True
            self._summary.tilt_source = TILT_FROM_TRUTH
        if t_sim_s is not None and math.isfinite(t_sim_s):
            self._sim_anchor = (t_ns, round(t_sim_s * _NS))
        if self._armed:
            self._tilt(self._clock(t_ns), abs(phi_deg))

    def _mode_change(self, t_ns: int, mode: str) -> None:
        self._mode = mode
        armed = mode == "armed"
        if armed == self._armed:
            return
        if armed:
            self._armed = True
            self._armed_since_ns = t_ns
            self._stretch_ns = None
            self._x_start = None
            self._x_away = 0.0
            self._open_window("release", t_ns)
            return
        self._armed = False
        self._armed_ns += self._last_t_ns - self._armed_since_ns
        ended = "fault" if mode == "fault" else "disarm"
        self._close_window(self._last_t_ns, ended)
        self._close_drift(self._last_t_ns, ended)

    def _close_drift(self, end_ns: int, ended: str) -> None:
        start = self._x_start
        if start is None:
            return
        self._x_start = None
        self._summary.drifts.append(
            Drift(
                t_s=self._t(self._armed_since_ns),
                armed_s=round((end_ns - self._armed_since_ns) / _NS, 6),
                start_x_m=start,
                end_x_m=self._x_last,
                drift_m=self._x_last - start,
                max_away_m=self._x_away,
                ended=ended,
            )
        )

    def _close_window(self, end_ns: int, ended: str) -> None:
        kind = self._window
        if kind is None:
            return
        self._window = None
        self._steady_from_ns = _NEVER
        start_ns = self._window_start_ns
        start_clock = self._window_start_clock_ns
        end_clock = self._clock(end_ns)
        stretch = self._stretch_ns
        candidate = None if stretch is None else max(stretch, start_clock)
        ok = (
            candidate is not None
            and ended != "fault"
            and (end_clock - candidate) >= SETTLE_HOLD_S * _NS
        )
        seconds = (
            round((candidate - start_clock) / _NS, 6) if ok and candidate is not None else None
        )
        if kind == "release":
            self._summary.releases.append(
                Release(
                    t_s=self._t(start_ns),
                    settled=ok,
                    settling_time_s=seconds,
                    max_tilt_deg=self._window_max_deg,
                    ended=ended,
                    max_tilt_steady_deg=self._steady_max_deg,
                )
            )
        else:
            self._summary.pushes.append(
                PushRecovery(
                    t_s=self._t(start_ns),
                    recovered=ok,
                    recovery_time_s=seconds,
                    max_tilt_deg=self._window_max_deg,
                    ended=ended,
                )
            )

    def _open_window(self, kind: str, t_ns: int) -> None:
        self._window = kind
        self._window_start_ns = t_ns
        self._window_start_clock_ns = self._clock(t_ns)
        self._window_max_deg = 0.0
        steady = kind == "release"
        self._steady_from_ns = (
            self._window_start_clock_ns + round(STEADY_AFTER_S * _NS) if steady else _NEVER
        )
        self._steady_max_deg = None

    def push(self, t_ns: int) -> None:
        """A push (disturbance) at ``t_ns``: closes the open window, opens a push window."""
        if not self._armed:
            self._summary.pushes.append(
                PushRecovery(
                    t_s=self._t(t_ns),
                    recovered=False,
                    recovery_time_s=None,
                    max_tilt_deg=0.0,
                    ended="not_armed",
                )
            )
            return
        self._t(t_ns)
        self._close_window(t_ns, "push")
        self._open_window("push", t_ns)

    def link(
        self,
        t_ns: int,
        *,
        connected: bool,
        frames: int,
        frames_per_s: float,
        lost: int,
        crc_errors: int,
        framing_errors: int,
        latency_ms_p50: float,
        latency_ms_p99: float,
    ) -> None:
        """One ``/link`` sample."""
        link = self._link
        t_s = self._t(t_ns)
        self._summary.link_lost = lost
        self._summary.link_crc_errors = crc_errors
        self._summary.link_framing_errors = framing_errors
        if not all(math.isfinite(v) for v in (frames_per_s, latency_ms_p50, latency_ms_p99)):
            return  # JSON has no NaN: the sample is left out of the series
        link.t_s.append(t_s)
        link.connected.append(connected)
        link.frames.append(frames)
        link.frames_per_s.append(frames_per_s)
        link.lost.append(lost)
        link.crc_errors.append(crc_errors)
        link.framing_errors.append(framing_errors)
        link.latency_ms_p50.append(latency_ms_p50)
        link.latency_ms_p99.append(latency_ms_p99)

    def params(self, t_ns: int, record: dict[str, Any]) -> None:
        """One ``/params`` message (the applied set), as a dict of its fields."""
        self._params.append(
            ParamChange(
                t_s=self._t(t_ns),
                hash=int(record["hash"]),
                k1=float(record["k1"]),
                k2=float(record["k2"]),
                q11=float(record["q11"]),
                q22=float(record["q22"]),
                r=float(record["r"]),
                kf_q_angle=float(record["kf_q_angle"]),
                kf_q_bias=float(record["kf_q_bias"]),
                kf_r=float(record["kf_r"]),
                loop_hz=int(record["loop_hz"]),
            )
        )

    def event(self, t_ns: int, level: int, name: str, message: str) -> None:
        """One ``/log`` entry; a name ending in ``.push`` is also a push."""
        if len(self._events) < MAX_EVENTS:
            self._events.append(
                EventEntry(t_s=self._t(t_ns), level=level, name=name, message=message)
            )
        else:
            self._t(t_ns)
            self._events_dropped += 1
        if name.endswith(".push"):
            self.push(t_ns)

    def sequence(self, lost: int, resyncs: int) -> None:
        """Frames lost and resynchronisations seen in the robot's sequence numbers (totals)."""
        self._summary.seq_lost = lost
        self._summary.seq_resyncs = resyncs

    def firmware(self, version: str) -> None:
        """The firmware version the robot announced (HELLO)."""
        self._summary.firmware = version

    def feed(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
        """Rebuild from a decoded message of a recording (salvage, reader).

        Parameters
        ----------
        topic : str
            The message's topic; unknown topics are ignored.
        t_ns : int
            Its log time.
        data : dict
            Its decoded JSON.

        """
        if topic == "/telemetry":
            self.telemetry(
                t_ns,
                _number(data["kf_angle_deg"]),
                _number(data["u"]),
                _number(data["J"]),
                str(data["mode"]),
                _number(data.get("x_m", math.nan)),
            )
        elif topic == "/link":
            self.link(
                t_ns,
                connected=bool(data.get("connected", True)),
                frames=int(data["frames"]),
                frames_per_s=_number(data.get("frames_per_s", 0.0)),
                lost=int(data["lost"]),
                crc_errors=int(data["crc_errors"]),
                framing_errors=int(data.get("framing_errors", 0)),
                latency_ms_p50=_number(data.get("latency_ms_p50", 0.0)),
                latency_ms_p99=_number(data["latency_ms_p99"]),
            )
        elif topic == "/params":
            self.params(t_ns, data)
        elif topic == "/sim/truth":
            self.truth(t_ns, _number(data["phi_deg"]), _number(data.get("t_sim_s", math.nan)))
        elif topic == "/log":
            self.event(t_ns, int(data["level"]), str(data["name"]), str(data["message"]))

    def build(self, *, rebuilt: bool = False) -> Overview:
        """The overview: closes the open bin and analysis window (call once, at the end).

        Parameters
        ----------
        rebuilt : bool
            Mark it as rebuilt from messages rather than recorded live.

        Returns
        -------
        Overview
            Ready to encode with ``msgspec.json.encode``.

        """
        self._close_bin()
        self._bin_end_ns = -1
        end_ns = self._last_t_ns
        if self._armed:
            self._armed_ns += end_ns - self._armed_since_ns
            self._close_drift(end_ns, "end")
            self._armed_since_ns = end_ns
        self._close_window(end_ns, "end")
        self._t_end_ns = max(self._t_end_ns, end_ns)
        summary = self._summary
        summary.armed_s = round(self._armed_ns / _NS, 6)
        windows = [r.max_tilt_deg for r in summary.releases]
        windows += [p.max_tilt_deg for p in summary.pushes if p.ended != "not_armed"]
        summary.max_tilt_deg = max(windows) if windows else None
        summary.J_end = self._j_end
        first = summary.releases[0] if summary.releases else None
        summary.settling_time_s = first.settling_time_s if first is not None else None
        return Overview(
            t0_ns=self._t0_ns or 0,
            t_end_ns=self._t_end_ns,
            bin_s=self._bin_s,
            rebuilt=rebuilt,
            telemetry=self._tel,
            link=self._link,
            params=self._params,
            events=self._events,
            events_dropped=self._events_dropped,
            summary=summary,
        )
